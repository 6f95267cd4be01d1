# docker compose -f docker/compose.yaml up --build    (from the repository root)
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

volumes:
  sculpt-data:
