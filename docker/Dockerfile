# toonlit: the service by default, `batch` by command.
#   docker build -f docker/Dockerfile -t toonlit:0.1.0 .
#   docker run -p 8000:8000 toonlit:0.1.0                       # toonlit serve (Mesa llvmpipe, CPU)
#   docker run -v $PWD/data:/data toonlit:0.1.0 batch /data/in --out /data/out   (scenes in ./data/in)
# NVIDIA GPUs: the NVIDIA Container Toolkit mounts the driver's EGL vendor library when the
# `graphics` capability is asked for; libglvnd then picks it over Mesa:
#   docker run --gpus all -e NVIDIA_DRIVER_CAPABILITIES=graphics,compute,utility -p 8000:8000 toonlit:0.1.0
# (check with `curl localhost:8000/readyz`: gl_renderer names the GPU instead of llvmpipe).
FROM debian:bookworm-slim

ENV DEBIAN_FRONTEND=noninteractive \
    PYTHONUNBUFFERED=1 \
    NVIDIA_VISIBLE_DEVICES=all \
    NVIDIA_DRIVER_CAPABILITIES=graphics,compute,utility

WORKDIR /opt/toonlit/src
COPY pyproject.toml requirements.lock requirements-build.lock README.md ./
COPY scripts ./scripts
COPY renderer ./renderer
COPY schemas ./schemas
COPY service ./service
# the preview page opens on this model in the cel look (GET /v1/demo-model)
COPY examples/models/CesiumMilkTruck.glb ./examples/models/CesiumMilkTruck.glb

# the same set-up script as `make`: system libraries (EGL, Mesa), Python, the project
RUN apt-get update -qq && apt-get install -y -qq --no-install-recommends ca-certificates curl \
    && VENV=/opt/toonlit/venv bash scripts/setup.sh \
    && rm -rf /var/lib/apt/lists/* /root/.cache

# ~/.cache holds Mesa's compiled shaders; compose and k8s mount a volume there, so a shader
# the driver compiled in an earlier container costs about 1 ms instead of a fresh compile
RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin toonlit \
    && mkdir -p /data /home/toonlit/.cache && chown toonlit /data /home/toonlit/.cache
ENV PATH=/opt/toonlit/venv/bin:$PATH
USER toonlit
WORKDIR /data
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s CMD curl -fsS http://127.0.0.1:8000/healthz || exit 1
ENTRYPOINT ["toonlit"]
CMD ["serve", "--host", "0.0.0.0", "--port", "8000"]
