# Lab deployment of navstudy: a zenoh router, PostgreSQL, the service and the policy runtime.
# The simulator joins with the `sim` profile; a lab with a real Jackal leaves it out and lets the
# robot join the router (its zenoh-bridge-ros2dds or zenoh-bridge-ros1, or on rmw_zenoh the
# robot's own zenoh router). The robot's wire is the runtime config's `ros`. See docker/README.md.
#
# Every container logs in to the router with its own identity, and the router lets each say only
# what policy_runtime/protocol/zenoh_access.py grants it. Make the logins once (into
# docker/zenoh/secrets/, which git ignores), then start:
#
#   docker compose -f docker/compose.yaml run --rm zenoh-credentials --robot jackal1
#   docker compose -f docker/compose.yaml --profile sim up --build -d
#
# Every ${VAR:-default} may be set in the shell or in docker/.env.
name: navstudy

# The runtime and the simulator share one image, tagged by its torch variant so that the CPU and
# a CUDA build (NAVSTUDY_TORCH_VARIANT=cu128, with compose.gpu.yaml) can sit side by side.
x-runtime: &runtime
  image: navstudy/runtime:${NAVSTUDY_TORCH_VARIANT:-cpu}
  build:
    context: ..
    dockerfile: docker/runtime.Dockerfile
    args:
      TORCH_VARIANT: ${NAVSTUDY_TORCH_VARIANT:-cpu}
  init: true
  restart: unless-stopped
  depends_on:
    zenoh-router:
      condition: service_started

# A file of docker/zenoh/secrets/, mounted read-only. Long syntax without create_host_path: before
# the credentials exist, `up` stops with "bind source path does not exist" instead of creating an
# empty directory in the file's place.
x-secret: &secret
  type: bind
  read_only: true
  bind:
    create_host_path: false

services:
  # One-shot, never started by `up`: makes (or extends) the zenoh logins in docker/zenoh/secrets:
  # users.txt (the passwords; existing ones are kept), router.json5 (the router's logins and access
  # list) and one client config per identity; arguments: --robot ID[=NAMESPACE], repeated. It runs
  # as root only to hand the files to uid 10001, the user of the navstudy containers, so that they
  # (and root) can read them and nobody else.
  zenoh-credentials:
    image: navstudy/service:local
    build:
      context: ..
      dockerfile: docker/service.Dockerfile
    profiles: ["setup"]
    user: "0:0"
    entrypoint:
      - /bin/sh
      - -c
      - >-
        navstudy zenoh credentials --out /secrets
        --dictionary-path /etc/navstudy/zenoh/users.txt
        --runtime-config ${NAVSTUDY_ROBOT_ID:-jackal1}=/etc/navstudy/runtime.yaml "$$@"
        && chown -R 10001:10001 /secrets && chmod 700 /secrets
      - zenoh-credentials
    volumes:
      - ./zenoh/secrets:/secrets
      # The runtime's own config: the access list grants the topics it names.
      - ${NAVSTUDY_RUNTIME_CONFIG:-./runtime.yaml}:/etc/navstudy/runtime.yaml:ro

  zenoh-router:
    # zenoh 1.x, the release line of the eclipse-zenoh clients (tests check the major version).
    image: eclipse/zenoh:1.10.1
    command: ["-c", "/etc/navstudy/zenoh/router.json5"]
    environment:
      # Refused logins (unknown user, wrong password, no credentials) are logged at debug by the
      # accept module; messages refused by the access list only at trace, where zenoh also logs a
      # line for every message it lets through (hundreds a second with a robot). So the default
      # logs refused logins only; for refused messages add
      # ",zenoh::net::routing::interceptor::access_control=trace" while you look (docker/README.md).
      RUST_LOG: "${NAVSTUDY_ZENOH_ROUTER_LOG:-warn,zenoh_transport::unicast::establishment::accept=debug}"
    volumes:
      - <<: *secret
        source: ./zenoh/secrets/router.json5
        target: /etc/navstudy/zenoh/router.json5
      - <<: *secret
        source: ./zenoh/secrets/users.txt
        target: /etc/navstudy/zenoh/users.txt
    ports:
      # Published so that a robot's bridge (or a laptop) on the lab network can join; every
      # connection must log in (docker/README.md, "zenoh logins").
      - "7447:7447/tcp"
    restart: unless-stopped

  postgres:
    image: postgres:16.15-bookworm
    environment:
      POSTGRES_USER: navstudy
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-navstudy}
      POSTGRES_DB: navstudy
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "--username", "navstudy", "--dbname", "navstudy"]
      interval: 5s
      timeout: 5s
      retries: 10
      start_period: 10s
    restart: unless-stopped

  service:
    image: navstudy/service:local
    build:
      context: ..
      dockerfile: docker/service.Dockerfile
    init: true
    restart: unless-stopped
    depends_on:
      postgres:
        condition: service_healthy
      zenoh-router:
        condition: service_started
    environment:
      NAVSTUDY_DATABASE_URL: postgresql+psycopg://navstudy:${POSTGRES_PASSWORD:-navstudy}@postgres:5432/navstudy
      NAVSTUDY_DATA_DIR: /data
      NAVSTUDY_ROBOT_ID: ${NAVSTUDY_ROBOT_ID:-jackal1}
      NAVSTUDY_ZENOH_CONFIG: /etc/navstudy/zenoh-client.json5
    volumes:
      - navstudy-data:/data
      - <<: *secret
        source: ./zenoh/secrets/service.json5
        target: /etc/navstudy/zenoh-client.json5
    ports:
      - "${NAVSTUDY_PORT:-8000}:8000"

  runtime:
    <<: *runtime
    # The encoder process gets the models' weights as shared memory (/dev/shm): the multimodal,
    # LiDAR and RGB models take about 130 MB there, beyond Docker's default of 64 MB.
    shm_size: 512m
    # NAVSTUDY_RUNTIME_FLAGS adds runtime flags: --allow-untrained runs learned planners without
    # their checkpoints (random weights), for trying the stack in simulation, never on a robot
    # with people; --device cuda insists on the GPU. The robot's wire is not a flag here but the
    # runtime config's `ros` and `ros_domain`, which the logins are made from as well: a `--ros`
    # over the file would speak keys the access list does not grant.
    command: >-
      runtime --robot ${NAVSTUDY_ROBOT_ID:-jackal1}
      --zenoh-config /etc/navstudy/zenoh-client.json5
      --config /etc/navstudy/runtime.yaml
      ${NAVSTUDY_RUNTIME_FLAGS:-}
    volumes:
      - <<: *secret
        source: ./zenoh/secrets/runtime-${NAVSTUDY_ROBOT_ID:-jackal1}.json5
        target: /etc/navstudy/zenoh-client.json5
      - ${NAVSTUDY_RUNTIME_CONFIG:-./runtime.yaml}:/etc/navstudy/runtime.yaml:ro
      - ${NAVSTUDY_CHECKPOINTS:-./checkpoints}:/checkpoints:ro

  sim:
    <<: *runtime
    profiles: ["sim"]
    # The simulated robot's wire (docker/README.md, "The robot's wire"): NAVSTUDY_ROS is ros2dds,
    # rmw_zenoh or ros1, NAVSTUDY_ROS_DOMAIN rmw_zenoh's domain id. They must say what the runtime
    # config's `ros` and `ros_domain` say: the runtime and the logins read the wire from that file
    # (so the access list grants the keys the runtime speaks); the simulator has no such file.
    command: >-
      sim --robot ${NAVSTUDY_ROBOT_ID:-jackal1}
      --zenoh-config /etc/navstudy/zenoh-client.json5
      --ros ${NAVSTUDY_ROS:-ros2dds} --ros-domain ${NAVSTUDY_ROS_DOMAIN:-0}
    volumes:
      - <<: *secret
        source: ./zenoh/secrets/sim-${NAVSTUDY_ROBOT_ID:-jackal1}.json5
        target: /etc/navstudy/zenoh-client.json5

volumes:
  pgdata:
  navstudy-data:
