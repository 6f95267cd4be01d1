# docker compose -f docker/compose.yaml up --build    (from the repository root)
services:
  sculpt-server:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: sculpt-server:latest
    ports:
      - "50051:50051"  # gRPC
      - "8080:8080"    # HTTP: /metrics, /healthz
    volumes:
      - sculpt-data:/data
    restart: unless-stopped
    stop_signal: SIGTERM
    stop_grace_period: 30s

volumes:
  sculpt-data:
