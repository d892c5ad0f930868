# The café mission with every role in its own container. Build an image that
# holds the hbt binary first (any Debian-based image with `hbt` on PATH):
#   cargo build --release -p hbt && docker build -t hbt -f deploy/Containerfile .
# then: docker compose -f deploy/compose.yaml up
# The sim is the router; Alex and the agents dial it by service name.
services:
  sim:
    image: hbt
    command: ["hbt", "sim", "cafe", "--mission", "cafe1", "--mode", "router", "--listen", "tcp/0.0.0.0:7447", "--timeout-ms", "30000"]
  alex:
    image: hbt
    command: ["hbt", "coordinator", "cafe", "--mission", "cafe1", "--connect", "tcp/sim:7447", "--timeout-ms", "30000"]
  arm:
    image: hbt
    command: ["hbt", "agent", "--robot", "arm", "cafe", "--mission", "cafe1", "--connect", "tcp/sim:7447", "--timeout-ms", "30000"]
  rover:
    image: hbt
    command: ["hbt", "agent", "--robot", "rover", "cafe", "--mission", "cafe1", "--connect", "tcp/sim:7447", "--timeout-ms", "30000"]
