# sculpt-server image: the server built with the project's own install script on Debian 12,
# the page (web/dist) built with npm in a Node.js stage, both run on bookworm-slim with only
# the shared libraries the binary loads; the server serves the page (--web-dir) on :8080.
#
#   docker compose -f docker/compose.yaml --profile single up --build   (from the repository root)
#   docker build -f docker/Dockerfile -t sculpt-server .                 (the image, by hand)

# --- the page ----------------------------------------------------------------------------
# note: the same build as `cd web && npm ci && npm run build` (docs/web.md): the packages
# pinned by web/package-lock.json, the protobuf code generated from proto/ at build time
FROM node:20-bookworm-slim AS web
WORKDIR /src/web
COPY web/package.json web/package-lock.json ./
RUN npm ci --no-audit --no-fund
COPY proto/ /src/proto/
COPY web/ ./
RUN npm run build

# --- build -------------------------------------------------------------------------------
FROM debian:bookworm AS build
WORKDIR /src
# note: the install script alone first, so editing sources does not reinstall the toolchain
COPY scripts/install-deps.sh scripts/install-deps.sh
RUN SCULPT_NO_WEB=1 bash scripts/install-deps.sh && rm -rf /var/lib/apt/lists/*
COPY . .
# note: -j with a number: a bare -j starts every compile at once and can exhaust memory
RUN cmake -S . -B build/release -DCMAKE_BUILD_TYPE=Release \
        -DSCULPT_BUILD_TESTS=OFF -DSCULPT_BUILD_BENCH=OFF \
 && cmake --build build/release -j"$(nproc)"
# the runtime packages: the Debian package that ships each shared library the binary loads
# (apt pulls in their own dependencies); fails the build if a library has no package
RUN set -eu; \
    : > /tmp/packages; \
    for lib in $(ldd build/release/server/sculpt-server | awk '$3 ~ /^\// {print $3}'); do \
      real=$(readlink -f "$lib"); found=; \
      for cand in "$lib" "$real" "/usr$lib" "/usr$real" "${lib#/usr}" "${real#/usr}"; do \
        pkg=$(dpkg -S "$cand" 2>/dev/null | head -n 1 | cut -d: -f1); \
        if [ -n "$pkg" ]; then echo "$pkg" >> /tmp/packages; found=1; break; fi; \
      done; \
      if [ -z "$found" ]; then echo "no Debian package ships $lib" >&2; exit 1; fi; \
    done; \
    sort -u /tmp/packages > /runtime-packages.txt; \
    cat /runtime-packages.txt

# --- runtime -----------------------------------------------------------------------------
FROM debian:bookworm-slim
COPY --from=build /runtime-packages.txt /tmp/runtime-packages.txt
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
        $(cat /tmp/runtime-packages.txt) curl \
 && rm -rf /var/lib/apt/lists/* /tmp/runtime-packages.txt
# note: not root; a named volume mounted on /data takes this ownership on first use
RUN useradd --system --uid 10001 --home-dir /data --shell /usr/sbin/nologin sculpt \
 && mkdir -p /data && chown sculpt:sculpt /data
COPY --from=build /src/build/release/server/sculpt-server /usr/local/bin/sculpt-server
COPY --from=web /src/web/dist /usr/share/sculpt/web
USER sculpt
WORKDIR /data
VOLUME /data
EXPOSE 50051 8080
STOPSIGNAL SIGTERM
HEALTHCHECK --interval=30s --timeout=3s --start-period=15s --retries=3 \
    CMD curl -fsS -o /dev/null http://localhost:8080/healthz || exit 1
ENTRYPOINT ["sculpt-server", "serve", "--bind", "0.0.0.0", "--grpc-port", "50051", \
            "--http-port", "8080", "--data-dir", "/data", "--web-dir", "/usr/share/sculpt/web"]
