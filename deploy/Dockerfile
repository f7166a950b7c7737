# syntax=docker/dockerfile:1
# evoctf: one image with both binaries (`coordinator`, `worker`).
# Build from the repository root:
#   docker build -f deploy/Dockerfile -t evoctf:latest .

FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
# protos are compiled with protox (no protoc); SQLite is bundled.
RUN cargo build --release --locked -p coordinator -p worker \
 && strip target/release/coordinator target/release/worker

FROM debian:bookworm-slim
# No build tools in the runtime image: the two binaries and CA certificates.
RUN apt-get update \
 && apt-get install -y --no-install-recommends ca-certificates \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --home-dir /data --create-home evoctf
COPY --from=build /src/target/release/coordinator /src/target/release/worker /usr/local/bin/
USER 10001
WORKDIR /data
VOLUME ["/data"]
# Inside a container the coordinator listens on all interfaces; it refuses
# to serve HTTP or gRPC there without a token, so set EVOCTF_TOKEN.
ENV EVOCTF_DB=/data/evoctf.db \
    EVOCTF_HTTP=0.0.0.0:8080 \
    EVOCTF_GRPC=0.0.0.0:50051 \
    RUST_LOG=info,sqlx=warn
EXPOSE 8080 50051
# Liveness without curl: bash's /dev/tcp against /healthz (coordinator only;
# worker containers override or disable it).
HEALTHCHECK --interval=15s --timeout=3s --start-period=10s \
  CMD bash -c 'exec 3<>/dev/tcp/127.0.0.1/8080 && printf "GET /healthz HTTP/1.0\r\n\r\n" >&3 && grep -q "200 OK" <&3'
ENTRYPOINT ["coordinator"]
