# TLS for gRPC on the compose stack (deploy/README.md, "TLS for gRPC"), laid
# over compose.yaml. Put server.pem, server.key and ca.pem in deploy/certs
# (or the directory EVOCTF_CERTS names), readable by the image's user
# (uid 10001), then:
#   docker compose -p evoctf -f deploy/compose.yaml -f deploy/tls.yaml up --build --scale worker=4
# The workers' address is set here, not in evoctf.env: compose.yaml's
# `environment:` (http://coordinator:50051) would override the env file.

services:
  coordinator:
    environment:
      EVOCTF_TLS_CERT: /certs/server.pem
      EVOCTF_TLS_KEY: /certs/server.key
    volumes:
      - ${EVOCTF_CERTS:-./certs}:/certs:ro

  worker:
    environment:
      EVOCTF_COORDINATOR: https://coordinator:50051
      EVOCTF_TLS_CA: /certs/ca.pem
    volumes:
      - ${EVOCTF_CERTS:-./certs}:/certs:ro
