# The Kagami stack in containers: one Zenoh router, one container per service, each service a
# Zenoh client of the router. One image (deploy/Dockerfile) runs every service with its own command.
#
#   docker compose up -d --build          # or: docker-compose up -d --build
#   open http://127.0.0.1:8080            # the operator console
#   docker compose down
#
# Where no image can be pulled, build a local base first and point the build at it:
#   deploy/base/build-base.sh && export KAGAMI_BASE_IMAGE=kagami-base:bookworm
#
# Host-side settings (environment or an .env file beside this one), see deploy/README.md:
#   KAGAMI_BASE_IMAGE         base image of the build              [python:3.11-slim-bookworm]
#   KAGAMI_IMAGE              name of the built image              [kagami:latest]
#   KAGAMI_ROBOT              robot namespace of every key, and the default robot profile [talos]
#   KAGAMI_LOG_LEVEL          debug | info | warning | error       [info]
#   KAGAMI_LOG_FORMAT         text | json                          [text]
#   KAGAMI_BIND               host address of the published ports  [127.0.0.1: this machine only]
#   KAGAMI_ROUTER_HOST_PORT   host port of the router (tools outside connect to tcp/HOST:PORT) [7447]
#   KAGAMI_CONSOLE_HOST_PORT  host port of the console web page    [8080]
#   KAGAMI_CREDENTIALS_DIR    credentials made by `kagami certs DIR` [./credentials]: REQUIRED,
#                             the router refuses every client without them (see deploy/README.md)
#   KAGAMI_CREDENTIALS_GID    group that may read the credential files (`id -g` of whoever ran
#                             `kagami certs`; the containers' user joins it)  [1000]
#   KAGAMI_CONSOLE_TOKEN      the console's login token            [a new one each start, logged]
#
# Security (on by default): every container logs in to the router with its own user/password and
# certificate (mutual TLS on tls/router:7447), and the router enforces the access control generated
# from the key table (kagami.protocol.keys.TOPICS): each service publishes only its own keys.
# Make the credentials once:  kagami certs ./credentials   (only ca.pem and each service's own
# folder are mounted into its container, read-only; nothing is in the image).
# Service options: KAGAMI_<SERVICE>_<OPTION> in a service's `environment` (for example in a
# docker-compose.override.yml); `docker compose run --rm sync python -m kagami.sync --help` lists them.

x-kagami: &kagami
  image: ${KAGAMI_IMAGE:-kagami:latest}
  build:
    context: .
    dockerfile: deploy/Dockerfile
    args:
      BASE_IMAGE: ${KAGAMI_BASE_IMAGE:-python:3.11-slim-bookworm}
  # A crashed service is restarted; one that keeps failing is given up after 5 tries.
  restart: on-failure:5
  stop_grace_period: 10s
  depends_on:
    router:
      condition: service_healthy
  group_add: ["${KAGAMI_CREDENTIALS_GID:-1000}"]

x-env: &env
  KAGAMI_ROBOT: ${KAGAMI_ROBOT:-talos}
  KAGAMI_MODE: client
  KAGAMI_CONNECT: tls/router:7447
  KAGAMI_CREDENTIALS: /run/kagami/credentials
  KAGAMI_LOG_LEVEL: ${KAGAMI_LOG_LEVEL:-info}
  KAGAMI_LOG_FORMAT: ${KAGAMI_LOG_FORMAT:-text}

# Healthy: the service's liveliness token kagami/<robot>/@alive/<service> is seen through the router.
x-health: &health
  interval: 10s
  timeout: 10s
  retries: 3
  start_period: 60s

services:
  router:
    <<: *kagami
    command: ["python", "-m", "kagami.runtime.router", "--config", "deploy/zenoh-router.json5"]
    depends_on: []
    restart: unless-stopped
    environment:
      <<: *env
      KAGAMI_CONNECT: tls/127.0.0.1:7447
      KAGAMI_USER: router
      KAGAMI_ROUTER_CREDENTIALS: /run/kagami/credentials
      KAGAMI_ROUTER_LOG_LEVEL: ${KAGAMI_LOG_LEVEL:-info}
      KAGAMI_ROUTER_LOG_FORMAT: ${KAGAMI_LOG_FORMAT:-text}
    volumes:
      - ${KAGAMI_CREDENTIALS_DIR:-./credentials}/ca.pem:/run/kagami/credentials/ca.pem:ro
      - ${KAGAMI_CREDENTIALS_DIR:-./credentials}/router:/run/kagami/credentials/router:ro
    ports:
      - "${KAGAMI_BIND:-127.0.0.1}:${KAGAMI_ROUTER_HOST_PORT:-7447}:7447"
    healthcheck:
      <<: *health
      test: ["CMD", "python", "deploy/healthcheck.py", "--router"]
      interval: 5s
      start_period: 20s

  perception:
    <<: *kagami
    command: ["python", "-m", "kagami.perception"]
    environment:
      <<: *env
      KAGAMI_USER: perception
    volumes:
      - ${KAGAMI_CREDENTIALS_DIR:-./credentials}/ca.pem:/run/kagami/credentials/ca.pem:ro
      - ${KAGAMI_CREDENTIALS_DIR:-./credentials}/perception:/run/kagami/credentials/perception:ro
    healthcheck:
      <<: *health
      test: ["CMD", "python", "deploy/healthcheck.py", "perception"]

  speech:
    <<: *kagami
    command: ["python", "-m", "kagami.speech"]
    environment:
      <<: *env
      KAGAMI_USER: speech
    volumes:
      - ${KAGAMI_CREDENTIALS_DIR:-./credentials}/ca.pem:/run/kagami/credentials/ca.pem:ro
      - ${KAGAMI_CREDENTIALS_DIR:-./credentials}/speech:/run/kagami/credentials/speech:ro
    healthcheck:
      <<: *health
      test: ["CMD", "python", "deploy/healthcheck.py", "speech"]

  sync:
    <<: *kagami
    command: ["python", "-m", "kagami.sync"]
    environment:
      <<: *env
      KAGAMI_USER: sync
    volumes:
      - ${KAGAMI_CREDENTIALS_DIR:-./credentials}/ca.pem:/run/kagami/credentials/ca.pem:ro
      - ${KAGAMI_CREDENTIALS_DIR:-./credentials}/sync:/run/kagami/credentials/sync:ro
    healthcheck:
      <<: *health
      test: ["CMD", "python", "deploy/healthcheck.py", "sync"]

  retarget:
    <<: *kagami
    command: ["python", "-m", "kagami.retarget"]
    environment:
      <<: *env
      KAGAMI_USER: retarget
    volumes:
      - ${KAGAMI_CREDENTIALS_DIR:-./credentials}/ca.pem:/run/kagami/credentials/ca.pem:ro
      - ${KAGAMI_CREDENTIALS_DIR:-./credentials}/retarget:/run/kagami/credentials/retarget:ro
    healthcheck:
      <<: *health
      test: ["CMD", "python", "deploy/healthcheck.py", "retarget"]

  servo:
    <<: *kagami
    command: ["python", "-m", "kagami.servo"]
    environment:
      <<: *env
      KAGAMI_USER: servo
      # the operator's e-stop/stop latch survives a crash and restart of the container (issue 18)
      KAGAMI_SERVO_STATE_DIR: /var/lib/kagami
    volumes:
      - servo-state:/var/lib/kagami
      - ${KAGAMI_CREDENTIALS_DIR:-./credentials}/ca.pem:/run/kagami/credentials/ca.pem:ro
      - ${KAGAMI_CREDENTIALS_DIR:-./credentials}/servo:/run/kagami/credentials/servo:ro
    # SCHED_FIFO for the e-stop path and the 200 Hz loop: add deploy/compose.realtime.yml where the
    # engine may grant an RLIMIT_RTPRIO (an engine that may not refuses to start the container)
    healthcheck:
      <<: *health
      test: ["CMD", "python", "deploy/healthcheck.py", "servo"]

  sim:
    <<: *kagami
    command: ["python", "-m", "kagami.sim"]
    environment:
      <<: *env
      KAGAMI_USER: sim
    volumes:
      - ${KAGAMI_CREDENTIALS_DIR:-./credentials}/ca.pem:/run/kagami/credentials/ca.pem:ro
      - ${KAGAMI_CREDENTIALS_DIR:-./credentials}/sim:/run/kagami/credentials/sim:ro
    healthcheck:
      <<: *health
      test: ["CMD", "python", "deploy/healthcheck.py", "sim"]

  console:
    <<: *kagami
    command: ["python", "-m", "kagami.console"]
    environment:
      <<: *env
      KAGAMI_USER: console
      KAGAMI_CONSOLE_HOST: 0.0.0.0
      KAGAMI_CONSOLE_PORT: "8080"
      KAGAMI_CONSOLE_TOKEN: ${KAGAMI_CONSOLE_TOKEN:-}
    volumes:
      - ${KAGAMI_CREDENTIALS_DIR:-./credentials}/ca.pem:/run/kagami/credentials/ca.pem:ro
      - ${KAGAMI_CREDENTIALS_DIR:-./credentials}/console:/run/kagami/credentials/console:ro
    ports:
      - "${KAGAMI_BIND:-127.0.0.1}:${KAGAMI_CONSOLE_HOST_PORT:-8080}:8080"
    healthcheck:
      <<: *health
      test: ["CMD", "python", "deploy/healthcheck.py", "console"]

volumes:
  servo-state: {}
