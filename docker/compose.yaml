# Lab deployment of navstudy: a zenoh router, PostgreSQL, the service and the policy runtime.
# The simulator joins with the `sim` profile; a lab with a real Jackal leaves it out and lets the
# robot's zenoh-bridge-ros2dds join the router. See docker/README.md.
#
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

services:
  zenoh-router:
    # zenoh 1.x, the release line of the eclipse-zenoh clients (tests check the major version).
    image: eclipse/zenoh:1.10.1
    command: ["-c", "/etc/zenoh/router.json5"]
    volumes:
      - ./zenoh/router.json5:/etc/zenoh/router.json5:ro
    ports:
      # Published so that a robot's bridge (or a laptop) on the lab network can join.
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
      - ./zenoh/client.json5:/etc/navstudy/zenoh-client.json5:ro
    ports:
      - "${NAVSTUDY_PORT:-8000}:8000"

  runtime:
    <<: *runtime
    # The encoder process gets the models' weights as shared memory (/dev/shm): the multimodal,
    # LiDAR and RGB models take about 130 MB there, beyond Docker's default of 64 MB.
    shm_size: 512m
    # NAVSTUDY_RUNTIME_FLAGS adds runtime flags: --allow-untrained runs learned planners without
    # their checkpoints (random weights), for trying the stack in simulation, never on a robot
    # with people; --device cuda insists on the GPU.
    command: >-
      runtime --robot ${NAVSTUDY_ROBOT_ID:-jackal1}
      --zenoh-config /etc/navstudy/zenoh-client.json5
      --config /etc/navstudy/runtime.yaml
      ${NAVSTUDY_RUNTIME_FLAGS:-}
    volumes:
      - ./zenoh/client.json5:/etc/navstudy/zenoh-client.json5:ro
      - ${NAVSTUDY_RUNTIME_CONFIG:-./runtime.yaml}:/etc/navstudy/runtime.yaml:ro
      - ${NAVSTUDY_CHECKPOINTS:-./checkpoints}:/checkpoints:ro

  sim:
    <<: *runtime
    profiles: ["sim"]
    command: >-
      sim --robot ${NAVSTUDY_ROBOT_ID:-jackal1}
      --zenoh-config /etc/navstudy/zenoh-client.json5
    volumes:
      - ./zenoh/client.json5:/etc/navstudy/zenoh-client.json5:ro

volumes:
  pgdata:
  navstudy-data:
