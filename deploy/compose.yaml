# One coordinator (its database on a named volume) and N workers:
#   cp deploy/evoctf.env.example deploy/evoctf.env   # and set a real token
#   docker compose -p evoctf -f deploy/compose.yaml up --build --scale worker=4
# The dashboard/REST port is published on loopback only.

services:
  coordinator:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    image: evoctf:latest
    env_file: evoctf.env
    environment:
      # Workers run in their own containers.
      EVOCTF_LOCAL_WORKERS: "0"
    volumes:
      - evoctf-data:/data
    ports:
      - "127.0.0.1:8080:8080"
    stop_grace_period: 30s
    restart: unless-stopped

  worker:
    image: evoctf:latest
    entrypoint: ["worker"]
    env_file: evoctf.env
    environment:
      EVOCTF_COORDINATOR: http://coordinator:50051
    healthcheck:
      disable: true
    depends_on:
      - coordinator
    stop_grace_period: 30s
    restart: unless-stopped

volumes:
  evoctf-data:
