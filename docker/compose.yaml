# From the repository root, one of the two (both publish the same ports):
#   docker compose -f docker/compose.yaml --profile single up --build    one server, SQLite
#   docker compose -f docker/compose.yaml --profile cluster up --build   the cluster
# The cluster (docs/cluster.md; what scripts/cluster.sh runs on one machine) is PostgreSQL,
# three replicas and HAProxy in front of them.
services:
  sculpt-server:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: sculpt-server:latest
    # note: published on the host's loopback only: both ports are plaintext until the
    # server has a certificate (docs/server.md, "What is safe to expose"). To publish them
    # further, mount a certificate and key and pass them (the healthcheck then needs https):
    #   command: ["--tls-cert", "/certs/server.crt", "--tls-key", "/certs/server.key"]
    #   volumes: ["./certs:/certs:ro"]
    ports:
      - "127.0.0.1:50051:50051"  # gRPC
      - "127.0.0.1:8080:8080"    # HTTP: the page, /ws, /api, /metrics, /healthz
    volumes:
      - sculpt-data:/data
    restart: unless-stopped
    stop_signal: SIGTERM
    stop_grace_period: 30s
    profiles: ["single"]

  postgres:
    profiles: ["cluster"]
    image: postgres:15
    environment:
      POSTGRES_USER: sculpt
      POSTGRES_DB: sculpt
      # note: the password comes from the file; the replicas' URI reads the same secret
      POSTGRES_PASSWORD_FILE: /run/secrets/pg_password
    secrets: [pg_password]
    volumes:
      - sculpt-pg:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "sculpt", "-d", "sculpt"]
      interval: 2s
      retries: 30
    restart: unless-stopped

  # the three replicas: the names docker/haproxy.cfg routes to, fixed ids
  sculpt-1: &replica
    profiles: ["cluster"]
    image: sculpt-server:latest
    build:
      context: ..
      dockerfile: docker/Dockerfile
    depends_on:
      postgres: {condition: service_healthy}
    secrets: [pg_password]
    # note: the image's entrypoint gives --data-dir; a replica replaces it with --store (and
    # names the image's page again)
    entrypoint: ["/bin/sh", "-c", "exec sculpt-server serve --bind 0.0.0.0 --grpc-port 50051 --http-port 8080 --web-dir /usr/share/sculpt/web --store \"postgresql://sculpt:$$(cat /run/secrets/pg_password)@postgres:5432/sculpt\" --replica-id $$REPLICA --advertise $$REPLICA:50051"]
    environment: {REPLICA: sculpt-1}
    restart: unless-stopped
    stop_signal: SIGTERM
    stop_grace_period: 30s
  sculpt-2:
    <<: *replica
    environment: {REPLICA: sculpt-2}
  sculpt-3:
    <<: *replica
    environment: {REPLICA: sculpt-3}

  haproxy:
    profiles: ["cluster"]
    image: haproxy:2.6
    volumes:
      - ./haproxy.cfg:/usr/local/etc/haproxy/haproxy.cfg:ro
    depends_on: [sculpt-1, sculpt-2, sculpt-3]
    ports:
      - "127.0.0.1:50051:50051"  # gRPC, routed by x-sculpt-session
      - "127.0.0.1:8080:8080"    # HTTP: the page, /ws?session=ID, /api
    restart: unless-stopped

secrets:
  pg_password:
    file: ./pg_password.txt  # one line; make it with: openssl rand -hex 16 > docker/pg_password.txt

volumes:
  sculpt-data:
  sculpt-pg:
