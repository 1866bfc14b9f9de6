# One image for every Kagami service and the router; docker-compose.yml runs it with a different
# command per service. The workspace is installed from the locked uv.lock (reproducible).
#
#   docker build -f deploy/Dockerfile -t kagami:latest .                          # public base image
#   docker build -f deploy/Dockerfile --build-arg BASE_IMAGE=kagami-base:bookworm \
#                -t kagami:latest .                                               # local base (deploy/base)
#
# The base image needs python3 (3.11) with the venv module, and ca-certificates. The build installs
# from PyPI and Debian's archive (g++ and Python's headers for the builder, libgomp1 and EGL for the
# image); add `--network host` where the default bridge network has no way out.
#
# Stages: `manifests` (what the dependency layer is built from), `deps` (compiler, uv, third-party
# wheels and the compiled kagami-retarget-native into /opt/kagami), `project` (the workspace's own
# members, editable, on top of `deps`), and the final image: the runtime libraries only (no
# compiler, no uv), /opt/kagami copied from `deps` plus what `project` added to it, and /app.
ARG BASE_IMAGE=python:3.11-slim-bookworm

# Stage 1: only the lock and every workspace member's pyproject.toml, at their paths (a new member
# needs no edit here), in /manifests; the whole source of the one compiled member,
# services/retarget/native, in /native. They change only when dependencies or the C++ code do, so
# the dependency layers (the third-party wheels, then the 45 s compilation) stay cached across other
# code changes, and a C++ change leaves the wheels' layer alone (timestamps zeroed: a layer's
# checksum depends on content only).
FROM ${BASE_IMAGE} AS manifests
COPY . /src
RUN mkdir /manifests /native && cd /src \
 && find . -name pyproject.toml -exec cp --parents {} /manifests/ \; \
 && cp uv.lock /manifests/ \
 && cp -r --parents services/retarget/native /native/ \
 && find /manifests /native -exec touch -h -d @0 {} +

# Stage 2: the builder, with a C++ compiler; third-party dependencies and the native member.
FROM ${BASE_IMAGE} AS deps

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

# g++ for kagami-retarget-native (CMake and Ninja come as wheels of its build requirements), and
# Python's headers where the base has none (Debian's python3; python:*-slim ships them).
RUN pkgs="g++" \
 && if [ ! -f "$(python3 -c 'import sysconfig; print(sysconfig.get_path("include"))')/Python.h" ]; then \
      pkgs="$pkgs libpython3-dev"; fi \
 && apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $pkgs >/dev/null \
 && rm -rf /var/lib/apt/lists/*

# uv, in a venv of its own (Debian's python3 has no pip; pip uses the system trust store here).
RUN python3 -m venv /opt/uv \
 && PIP_CERT=/etc/ssl/certs/ca-certificates.crt /opt/uv/bin/pip install --no-cache-dir -q "uv==${UV_VERSION}" \
 && ln -s /opt/uv/bin/uv /usr/local/bin/uv

WORKDIR /app

# Third-party dependencies: a layer that changes only with uv.lock or a pyproject.toml.
COPY --from=manifests /manifests/ ./
RUN uv sync --frozen --no-dev --no-install-workspace --python python3

# The native member, compiled here (its CMake build folder dropped): a layer that changes only with
# its sources.
COPY --from=manifests /native/ ./
RUN uv sync --frozen --no-dev --inexact --package kagami-retarget-native --python python3 \
 && rm -rf services/retarget/native/build

# Stage 3: the project itself (.dockerignore keeps .venv, .git and build outputs out): the other
# workspace members, editable. The native member stays as `deps` built it: not reinstalled
# (--no-install-package; uv would rebuild it, its sources' ctimes are new here) and not removed
# (--inexact; the environment is otherwise exactly the lock's already). The files this sync adds
# to /opt/kagami or changes in it (size or time) are collected into /opt/project, a few kB, for the
# final image; the sync must remove nothing (the build fails if it does).
FROM deps AS project
COPY . .
RUN cd /opt/kagami \
 && find . | sort >/tmp/paths.before \
 && find . ! -type d -printf '%s %T@ %p\n' | sort >/tmp/files.before \
 && cd /app && uv sync --frozen --no-dev --inexact --no-install-package kagami-retarget-native --python python3 \
 && cd /opt/kagami \
 && find . | sort | comm -23 /tmp/paths.before - >/tmp/removed \
 && if [ -s /tmp/removed ]; then echo "the project sync removed from /opt/kagami:" >&2; cat /tmp/removed >&2; exit 1; fi \
 && mkdir /opt/project \
 && find . ! -type d -printf '%s %T@ %p\n' | sort | comm -13 /tmp/files.before - | cut -d' ' -f3- \
    | while IFS= read -r f; do cp -a --parents "$f" /opt/project/ || exit 1; done \
 && echo "project files in /opt/kagami: $(find /opt/project ! -type d | wc -l)" \
 && rm /tmp/paths.before /tmp/files.before /tmp/removed

# The image: no compiler, no uv.
FROM ${BASE_IMAGE}

ENV LANG=C.UTF-8 \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    PATH=/opt/kagami/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin

# Shared libraries the wheels expect from the system: OpenMP's libgomp (Pinocchio, coal) and EGL
# with Mesa's software renderer (the sim's offscreen cameras, MUJOCO_GL=egl).
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      libgomp1 libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri >/dev/null \
 && rm -rf /var/lib/apt/lists/*

# The environment in two layers: the dependencies (cached while only the project's code changes),
# then the project's few files in it; then the sources the editable members point at.
COPY --from=deps /opt/kagami /opt/kagami
COPY --from=project /opt/project/ /opt/kagami/
COPY --from=project /app /app
WORKDIR /app

RUN python -c "import zenoh, numpy, cv2, pinocchio, coal, viser, kagami.runtime.router, kagami.robot, kagami.clip.cli" \
 && python -c "from kagami.retarget.native import NATIVE_ERROR; assert NATIVE_ERROR is None, NATIVE_ERROR" \
 && MUJOCO_GL=egl python -c "import mujoco; mujoco.GLContext(64, 64).make_current()" \
 && useradd --create-home --home-dir /home/kagami --uid 10001 kagami \
 && install -d -o kagami -g kagami /var/lib/kagami

USER kagami
# Every service joins the router as a Zenoh client (override per service in docker-compose.yml).
ENV KAGAMI_MODE=client \
    KAGAMI_CONNECT=tcp/router:7447
EXPOSE 7447 8080
CMD ["python", "-m", "kagami.runtime.router", "--config", "deploy/zenoh-router.json5"]
