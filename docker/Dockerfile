# gnrad render service: a multi-stage build of the release binary into a slim, non-root
# image. Build from the repository root:
#   docker build -f docker/Dockerfile -t gnrad .
#   docker run -p 8080:8080 gnrad
# (No Docker engine runs on the development machines: this file is untested there.)

FROM rust:1-slim-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock rustfmt.toml ./
COPY src src
COPY api api
COPY scenes scenes
COPY web web
COPY benches benches
RUN cargo build --release --locked --bin gnrad

FROM debian:bookworm-slim
RUN apt-get update \
    && apt-get install -y --no-install-recommends curl ca-certificates \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --home-dir /var/lib/gnrad --create-home gnrad
COPY --from=build /src/target/release/gnrad /usr/local/bin/gnrad
COPY --from=build /src/scenes /usr/share/gnrad/scenes
USER gnrad
WORKDIR /var/lib/gnrad
ENV GNRAD_ADDR=0.0.0.0:8080
EXPOSE 8080
# Healthy = ready to take and run jobs: /readyz writes to the job store (and checks the
# data directory's free space); /healthz would only say the process is up.
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s --retries=3 \
    CMD curl -fsS http://127.0.0.1:8080/readyz || exit 1
ENTRYPOINT ["gnrad", "serve"]
