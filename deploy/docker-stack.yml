# mapp on a Docker swarm (`docker stack deploy`): one zenoh router service, the coordinator,
# agents and trackers on an overlay network, zenoh config files as swarm configs.
#   docker build -f deploy/Dockerfile -t registry.example.org/mapp:0.1.0 . && docker push ...
#   cd deploy
#   MAPP_IMAGE=registry.example.org/mapp:0.1.0 MAPP_AGENTS=4 docker stack deploy -c docker-stack.yml mapp
# With TLS / mutual TLS (certificates become swarm secrets):
#   ... docker stack deploy -c docker-stack.yml -c docker-compose.tls.yml mapp
# The planning service, its warm pool the agents and trackers:
#   MAPP_IMAGE=... MAPP_SERVICE=service MAPP_AGENTS=8 MAPP_TRACKERS=8 docker stack deploy -c docker-stack.yml mapp
# Variables: as in docker-compose.yml, plus
#   MAPP_IMAGE      the mapp image in a registry every node can pull from (required)
#   MAPP_AGENTS     agent replicas (4): at least one per robot of SCENARIO; extra ones are spares
#   MAPP_TRACKERS   tracker replicas (4)
#   MAPP_SERVICE    agents and trackers join the warm pool of the `service` service (`service`)
#                   instead of one run (empty: they serve the run of the coordinator)
# Swarm configs are immutable: after editing a file in zenoh/, `docker stack rm mapp` first.
version: "3.8"

x-mapp: &mapp
  image: ${MAPP_IMAGE:?set MAPP_IMAGE to the mapp image in your registry}
  init: true
  environment:
    MAPP_RUN_ID: ${MAPP_RUN_ID:-demo}
    MAPP_SERVICE: ${MAPP_SERVICE:-}
    MAPP_ZENOH_CONNECT: ${MAPP_ZENOH_CONNECT:-tcp/router:7447}
    MAPP_ZENOH_CONFIG: ${MAPP_ZENOH_CONFIG:-/etc/mapp/zenoh/client.json5}
    MAPP_AGENT_IDLE_TIMEOUT: ${MAPP_AGENT_IDLE_TIMEOUT:-300}
  configs:
    - source: zenoh-client
      target: /etc/mapp/zenoh/client.json5
    - source: zenoh-client-tls
      target: /etc/mapp/zenoh/client-tls.json5
  networks:
    - mapp

services:
  router:
    image: eclipse/zenoh:1.10.2
    init: true
    command: -c ${MAPP_ROUTER_CONFIG:-/etc/zenoh/router.json5} ${ZENOH_ROUTER_ARGS:-}
    environment:
      RUST_LOG: ${RUST_LOG:-info}
    configs:
      - source: zenoh-router
        target: /etc/zenoh/router.json5
      - source: zenoh-router-acl
        target: /etc/zenoh/router-acl.json5
      - source: zenoh-router-tls
        target: /etc/zenoh/router-tls.json5
      - source: zenoh-router-tls-acl
        target: /etc/zenoh/router-tls-acl.json5
    networks:
      - mapp
    deploy:
      replicas: 1
      restart_policy:
        condition: any

  coordinator:
    <<: *mapp
    command: >-
      mapp-coordinator ${SCENARIO:-scenario1-4}
      --out /data/out/${MAPP_RUN_ID:-demo}
      --agent-wait ${MAPP_AGENT_WAIT:-120}
      ${MAPP_COORDINATOR_ARGS:-}
    volumes:
      - mapp-out:/data/out
    deploy:
      replicas: 1
      # the output volume is local to a node: keep the coordinator on a manager
      placement:
        constraints:
          - node.role == manager
      restart_policy:
        condition: on-failure
        delay: 5s
        max_attempts: 3

  # the planning service: a job queue over the agents and trackers that join it
  service:
    <<: *mapp
    command: >-
      mapp serve --agents 0 --trackers 0 --state /data/state
      --agent-wait ${MAPP_AGENT_WAIT:-120}
    volumes:
      - mapp-state:/data/state
    deploy:
      replicas: 1
      # its state volume is local to a node: keep it on a manager
      placement:
        constraints:
          - node.role == manager
      restart_policy:
        condition: any
        delay: 5s

  agent:
    <<: *mapp
    command: ["mapp-agent"]
    deploy:
      replicas: ${MAPP_AGENTS:-4}
      restart_policy:
        condition: on-failure
        delay: 5s

  tracker:
    <<: *mapp
    command: ["mapp-tracker"]
    deploy:
      replicas: ${MAPP_TRACKERS:-4}
      restart_policy:
        condition: on-failure
        delay: 5s

networks:
  mapp:
    driver: overlay
    attachable: true

volumes:
  mapp-out:
  mapp-state:

configs:
  zenoh-client:
    file: ./zenoh/client.json5
  zenoh-client-tls:
    file: ./zenoh/client-tls.json5
  zenoh-router:
    file: ./zenoh/router.json5
  zenoh-router-acl:
    file: ./zenoh/router-acl.json5
  zenoh-router-tls:
    file: ./zenoh/router-tls.json5
  zenoh-router-tls-acl:
    file: ./zenoh/router-tls-acl.json5
