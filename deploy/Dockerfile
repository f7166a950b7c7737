# evoctf: one image with both binaries (`coordinator`, `worker`).
#
# From the public images (compiles in the Rust image), from the repository
# root:
#   DOCKER_BUILDKIT=1 docker build -f deploy/Dockerfile -t evoctf:latest .
#
# Where no public registry is reachable (deploy/README.md, "Offline"): any
# Debian bookworm image as the runtime base (e.g. one made with debootstrap
# and `docker import`), and binaries built on a bookworm host, copied from
# the build context's `PREBUILT` directory:
#   DOCKER_BUILDKIT=1 docker build -f deploy/Dockerfile \
#     --build-arg RUNTIME_IMAGE=evoctf-base:bookworm \
#     --build-arg BINARIES=prebuilt --build-arg PREBUILT=target/release \
#     -t evoctf:latest .
#
# BuildKit builds only the stages the image needs, so the `build` stage is
# never run for BINARIES=prebuilt, nor the `prebuilt` one otherwise. No
# `# syntax=` line: the frontend built into the engine is used, nothing is
# pulled for it.

ARG BUILD_IMAGE=rust:1.95-bookworm
ARG RUNTIME_IMAGE=debian:bookworm-slim
# `build`: compile in BUILD_IMAGE; `prebuilt`: take them from PREBUILT.
ARG BINARIES=build

FROM ${BUILD_IMAGE} AS build
WORKDIR /src
COPY . .
# protos are compiled with protox (no protoc); SQLite is bundled.
RUN cargo build --release --locked -p coordinator -p worker \
 && mkdir /out \
 && cp target/release/coordinator target/release/worker /out/ \
 && strip /out/coordinator /out/worker

FROM scratch AS prebuilt
ARG PREBUILT=target/release
COPY ${PREBUILT}/coordinator ${PREBUILT}/worker /out/

FROM ${BINARIES} AS binaries

FROM ${RUNTIME_IMAGE}
# No build tools and no packages added: the two binaries are all there is
# (TLS roots are compiled into them; SQLite is bundled).
RUN useradd --system --uid 10001 --home-dir /data --create-home evoctf
COPY --from=binaries /out/coordinator /out/worker /usr/local/bin/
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
