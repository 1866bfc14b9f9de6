# One image for every Kagami service and the router; docker-compose.yml runs it with a different
# command per service. The workspace is installed from the locked uv.lock (reproducible).
#
#   docker build -f deploy/Dockerfile -t kagami:latest .                          # public base image
#   docker build -f deploy/Dockerfile --build-arg BASE_IMAGE=kagami-base:bookworm \
#                -t kagami:latest .                                               # local base (deploy/base)
#
# The base image needs python3 (3.11) with the venv module, and ca-certificates. The build installs
# from PyPI and Debian's archive (libgomp1); add `--network host` where the default bridge network
# has no way out.
ARG BASE_IMAGE=python:3.11-slim-bookworm

# Stage 1: only the lock and every workspace member's pyproject.toml, at their paths (a new member
# needs no edit here). Its files change only when dependencies do, so stage 2's dependency layer
# stays cached across code changes (timestamps zeroed: the layer's checksum depends on content only).
FROM ${BASE_IMAGE} AS manifests
COPY . /src
RUN mkdir /manifests && cd /src \
 && find . -name pyproject.toml -exec cp --parents {} /manifests/ \; \
 && cp uv.lock /manifests/ \
 && find /manifests -exec touch -h -d @0 {} +

FROM ${BASE_IMAGE}

ARG UV_VERSION=0.13.14
ENV LANG=C.UTF-8 \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    UV_PROJECT_ENVIRONMENT=/opt/kagami \
    UV_PYTHON_DOWNLOADS=never \
    UV_SYSTEM_CERTS=1 \
    UV_LINK_MODE=copy \
    UV_NO_CACHE=1 \
    PATH=/opt/kagami/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin

# Shared libraries the wheels expect from the system: OpenMP's libgomp (Pinocchio, coal) and EGL
# with Mesa's software renderer (the sim's offscreen cameras, MUJOCO_GL=egl).
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      libgomp1 libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri >/dev/null \
 && rm -rf /var/lib/apt/lists/*

# uv, in a venv of its own (Debian's python3 has no pip; pip uses the system trust store here).
RUN python3 -m venv /opt/uv \
 && PIP_CERT=/etc/ssl/certs/ca-certificates.crt /opt/uv/bin/pip install --no-cache-dir -q "uv==${UV_VERSION}" \
 && ln -s /opt/uv/bin/uv /usr/local/bin/uv

WORKDIR /app

# Third-party dependencies first (a layer that changes only with uv.lock or a pyproject.toml).
COPY --from=manifests /manifests/ ./
RUN uv sync --frozen --no-dev --no-install-workspace --python python3

# The project itself (.dockerignore keeps .venv, .git and build outputs out).
COPY . .
RUN uv sync --frozen --no-dev --python python3 \
 && python -c "import zenoh, numpy, cv2, pinocchio, coal, viser, kagami.runtime.router" \
 && MUJOCO_GL=egl python -c "import mujoco; mujoco.GLContext(64, 64).make_current()" \
 && useradd --create-home --home-dir /home/kagami --uid 10001 kagami

USER kagami
# Every service joins the router as a Zenoh client (override per service in docker-compose.yml).
ENV KAGAMI_MODE=client \
    KAGAMI_CONNECT=tcp/router:7447
EXPOSE 7447 8080
CMD ["python", "-m", "kagami.runtime.router", "--config", "deploy/zenoh-router.json5"]
