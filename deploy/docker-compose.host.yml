# Every container on the host's network (no bridge, no published ports): an override instead
# of docker-compose.ports.yml, for a Docker engine run without a bridge
# (`dockerd --bridge=none --iptables=false`). The processes reach the router on the loopback;
# the router listens on the host's port 7447 (7443 with TLS), on every address of the host.
#   docker compose -f docker-compose.yml -f docker-compose.host.yml up -d router ...
#   with TLS, add -f docker-compose.tls.yml after this file and set
#   MAPP_ZENOH_CONNECT_TLS=tls/localhost:7443 (a name in the router's certificate)
version: "3.8"

x-host: &host
  network_mode: host
  environment:
    MAPP_ZENOH_CONNECT: ${MAPP_ZENOH_CONNECT:-tcp/127.0.0.1:7447}

services:
  router:
    network_mode: host
  coordinator: *host
  service: *host
  agent: *host
  tracker: *host
