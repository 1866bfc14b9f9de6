# Real-time scheduling for the servo (issue 18): SCHED_FIFO for its e-stop path and 200 Hz loop.
# An override, not the default: an engine that may not raise RLIMIT_RTPRIO (rootless Docker, a
# container inside a container, some CI runners) refuses to start a container that asks for it
# ("error setting rlimit type 14: operation not permitted"). Where it is allowed:
#
#   docker compose -f docker-compose.yml -f deploy/compose.realtime.yml up
#
# The servo runs as a normal user in its container, so the allowance is a ulimit, not CAP_SYS_NICE.
# Without this file the servo lowers its niceness instead, where permitted; its log says which.
services:
  servo:
    ulimits:
      rtprio: 20
