# syntax=docker/dockerfile:1
# The navstudy policy runtime, which also runs the simulator (`navstudy sim`).
# CPU torch by default; a CUDA build with --build-arg TORCH_VARIANT=cu128 (any variant that the
# PyTorch wheel index has for the torch version pinned in pyproject.toml).
# Build from the repository root: docker compose -f docker/compose.yaml build runtime

FROM python:3.11.14-slim-bookworm AS build
ARG TORCH_VARIANT=cpu
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    PATH=/opt/venv/bin:$PATH
RUN python -m venv /opt/venv
WORKDIR /src
# torch alone from the variant's index (--no-deps: its dependencies come from PyPI with the other
# pins below, where `torch==X` is already met by the local `X+cpu` / `X+cu128` build).
COPY pyproject.toml docker/constraints.txt docker/requirements_from_pyproject.py ./
RUN python requirements_from_pyproject.py --only torch > torch.txt \
 && pip install --no-cache-dir --no-deps \
      --index-url "https://download.pytorch.org/whl/${TORCH_VARIANT}" --requirement torch.txt \
 && python requirements_from_pyproject.py > requirements.txt \
 && pip install --no-cache-dir --constraint constraints.txt --requirement requirements.txt
COPY README.md ./
COPY service/ service/
COPY questionnaires/ questionnaires/
COPY analysis/ analysis/
COPY policy_runtime/ policy_runtime/
RUN pip install --no-cache-dir --no-deps .

FROM python:3.11.14-slim-bookworm
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1
RUN groupadd --system --gid 10001 navstudy \
 && useradd --system --uid 10001 --gid navstudy --home-dir /app --shell /usr/sbin/nologin navstudy \
 && mkdir -p /app /checkpoints \
 && chown navstudy:navstudy /app
COPY --from=build /opt/venv /opt/venv
WORKDIR /app
USER 10001:10001
ENTRYPOINT ["navstudy"]
CMD ["runtime", "--robot", "jackal1", "--zenoh-config", "/etc/navstudy/zenoh-client.json5", "--config", "/etc/navstudy/runtime.yaml"]
