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

x-env: &env
  KAGAMI_ROBOT: ${KAGAMI_ROBOT:-talos}
  KAGAMI_MODE: client
  KAGAMI_CONNECT: tcp/router:7447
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
      KAGAMI_CONNECT: tcp/127.0.0.1:7447
      KAGAMI_ROUTER_LOG_LEVEL: ${KAGAMI_LOG_LEVEL:-info}
      KAGAMI_ROUTER_LOG_FORMAT: ${KAGAMI_LOG_FORMAT:-text}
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
    environment: *env
    healthcheck:
      <<: *health
      test: ["CMD", "python", "deploy/healthcheck.py", "perception"]

  speech:
    <<: *kagami
    command: ["python", "-m", "kagami.speech"]
    environment: *env
    healthcheck:
      <<: *health
      test: ["CMD", "python", "deploy/healthcheck.py", "speech"]

  sync:
    <<: *kagami
    command: ["python", "-m", "kagami.sync"]
    environment: *env
    healthcheck:
      <<: *health
      test: ["CMD", "python", "deploy/healthcheck.py", "sync"]

  retarget:
    <<: *kagami
    command: ["python", "-m", "kagami.retarget"]
    environment: *env
    healthcheck:
      <<: *health
      test: ["CMD", "python", "deploy/healthcheck.py", "retarget"]

  servo:
    <<: *kagami
    command: ["python", "-m", "kagami.servo"]
    environment:
      <<: *env
      # the operator's e-stop/stop latch survives a crash and restart of the container (issue 18)
      KAGAMI_SERVO_STATE_DIR: /var/lib/kagami
    volumes:
      - servo-state:/var/lib/kagami
    # SCHED_FIFO for the e-stop path and the 200 Hz loop, where the host allows it (else niceness)
    ulimits:
      rtprio: 20
    healthcheck:
      <<: *health
      test: ["CMD", "python", "deploy/healthcheck.py", "servo"]

  sim:
    <<: *kagami
    command: ["python", "-m", "kagami.sim"]
    environment: *env
    healthcheck:
      <<: *health
      test: ["CMD", "python", "deploy/healthcheck.py", "sim"]

  console:
    <<: *kagami
    command: ["python", "-m", "kagami.console"]
    environment:
      <<: *env
      KAGAMI_CONSOLE_HOST: 0.0.0.0
      KAGAMI_CONSOLE_PORT: "8080"
    ports:
      - "${KAGAMI_BIND:-127.0.0.1}:${KAGAMI_CONSOLE_HOST_PORT:-8080}:8080"
    healthcheck:
      <<: *health
      test: ["CMD", "python", "deploy/healthcheck.py", "console"]

volumes:
  servo-state: {}
