# The runtime on an NVIDIA GPU. Needs the NVIDIA Container Toolkit on the host and a CUDA build
# of the runtime image (docker/README.md, "CUDA"):
#
#   NAVSTUDY_TORCH_VARIANT=cu128 docker compose -f docker/compose.yaml -f docker/compose.gpu.yaml up --build -d
services:
  runtime:
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: 1
              capabilities: [gpu]
