# syntax=docker/dockerfile:1
#
# fechner serve, with the libraries of policies/.
#   docker build -t fechner .
#   docker run --rm -p 8080:8080 fechner

FROM rust:1-slim-bookworm AS builder
WORKDIR /build

# Dependencies first, against stub sources, so that editing src/ reuses this layer.
COPY Cargo.toml Cargo.lock ./
RUN mkdir src benches \
    && echo 'fn main() {}' > src/main.rs \
    && touch src/lib.rs \
    && echo 'fn main() {}' > benches/core.rs \
    && cargo build --release --locked \
    && rm -rf src benches

# The crate itself. The binary compiles in the reference library, the OpenAPI document
# and the web page.
COPY src ./src
COPY benches ./benches
COPY api ./api
COPY policies ./policies
COPY web ./web
# The stubs' artifacts are newer than the copied sources; remove them so cargo rebuilds.
RUN rm -rf target/release/.fingerprint/fechner-* target/release/deps/fechner-* target/release/deps/libfechner-* \
    && cargo build --release --locked \
    && install -D -m 0755 target/release/fechner /out/fechner

FROM debian:bookworm-slim

# curl for the HEALTHCHECK only. Not pinned (DL3008): bookworm's security updates remove the
# superseded versions from the archive, so a pin would break rebuilds; the base tag fixes
# the Debian release.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends ca-certificates curl \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --no-create-home --home-dir /srv/fechner --shell /usr/sbin/nologin fechner

COPY --from=builder /out/fechner /usr/local/bin/fechner
COPY policies /srv/fechner/policies

USER 10001
WORKDIR /srv/fechner
ENV FECHNER_ADDR=0.0.0.0:8080 \
    FECHNER_POLICIES=/srv/fechner/policies
EXPOSE 8080
HEALTHCHECK --interval=10s --timeout=3s --start-period=10s --retries=3 \
    CMD ["sh", "-c", "curl -fsS \"http://127.0.0.1:${FECHNER_ADDR##*:}/healthz\" > /dev/null || exit 1"]

ENTRYPOINT ["fechner"]
CMD ["serve"]
