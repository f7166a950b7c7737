# One coordinator (its database on a named volume) and N workers:
#   cp deploy/evoctf.env.example deploy/evoctf.env   # and set a real token
#   docker compose -p evoctf -f deploy/compose.yaml up --build --scale worker=4
# The dashboard/REST port is published on loopback only. What can be set
# from the environment (all optional): EVOCTF_IMAGE (the image's name),
# EVOCTF_ENV_FILE (the env file), EVOCTF_HTTP_PORT (the published port),
# and the Dockerfile's build arguments EVOCTF_BUILD_IMAGE,
# EVOCTF_RUNTIME_IMAGE, EVOCTF_BINARIES (deploy/README.md, "Offline").

services:
  coordinator:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
      args:
        BUILD_IMAGE: ${EVOCTF_BUILD_IMAGE:-rust:1.95-bookworm}
        RUNTIME_IMAGE: ${EVOCTF_RUNTIME_IMAGE:-debian:bookworm-slim}
        BINARIES: ${EVOCTF_BINARIES:-build}
    image: ${EVOCTF_IMAGE:-evoctf:latest}
    env_file: ${EVOCTF_ENV_FILE:-evoctf.env}
    environment:
      # Workers run in their own containers. They hold the operator's
      # token (the env file), so they join trusted and are spot-checked
      # (docs/RELIABILITY.md §3a): a stack scaled to one worker never waits
      # for a second opinion.
      EVOCTF_LOCAL_WORKERS: "0"
    volumes:
      - evoctf-data:/data
    ports:
      - "127.0.0.1:${EVOCTF_HTTP_PORT:-8080}:8080"
    stop_grace_period: 30s
    restart: unless-stopped

  worker:
    image: ${EVOCTF_IMAGE:-evoctf:latest}
    entrypoint: ["worker"]
    env_file: ${EVOCTF_ENV_FILE:-evoctf.env}
    environment:
      EVOCTF_COORDINATOR: http://coordinator:50051
      # Each worker's /metrics, on the stack's network only (scraped by
      # deploy/prometheus/compose.yml, which finds every replica by name).
      EVOCTF_WORKER_METRICS: 0.0.0.0:9100
    expose:
      - "9100"
    healthcheck:
      disable: true
    depends_on:
      - coordinator
    stop_grace_period: 30s
    restart: unless-stopped

volumes:
  evoctf-data:
