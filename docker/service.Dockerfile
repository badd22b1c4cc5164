# syntax=docker/dockerfile:1
# The navstudy service: FastAPI, SQLModel, the study pages and the analysis, without torch
# (the service never imports it, see shared design), which keeps the image about 1 GB smaller.
# Build from the repository root: docker compose -f docker/compose.yaml build service

FROM python:3.11.14-slim-bookworm AS build
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    PATH=/opt/venv/bin:$PATH
RUN python -m venv /opt/venv
WORKDIR /src
# Dependencies first, from pyproject.toml alone, so that a change of code reuses this layer.
COPY pyproject.toml docker/constraints.txt docker/requirements_from_pyproject.py ./
RUN python requirements_from_pyproject.py --without torch > requirements.txt \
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
    PYTHONUNBUFFERED=1 \
    NAVSTUDY_DATA_DIR=/data
# A fixed uid, so that files in the data volume keep their owner across image rebuilds.
RUN groupadd --system --gid 10001 navstudy \
 && useradd --system --uid 10001 --gid navstudy --home-dir /app --shell /usr/sbin/nologin navstudy \
 && mkdir -p /app /data \
 && chown navstudy:navstudy /app /data
COPY --from=build /opt/venv /opt/venv
WORKDIR /app
USER 10001:10001
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=5s --start-period=60s --retries=3 \
  CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=4)"]
ENTRYPOINT ["navstudy"]
CMD ["serve", "--host", "0.0.0.0", "--port", "8000"]
