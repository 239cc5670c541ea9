# docker compose -f docker/compose.yaml up --build
services:
  toonlit:
    image: toonlit:0.1.0
    build:
      context: ..
      dockerfile: docker/Dockerfile
    command: ["serve", "--host", "0.0.0.0", "--port", "8000"]
    ports:
      - "8000:8000"
    environment:
      TOONLIT_QUEUE_SIZE: "32"
      TOONLIT_RENDER_TIMEOUT: "60"
    volumes:
      # Mesa's on-disk shader cache outlives the container: a key compiled before costs ~1 ms
      - mesa-shader-cache:/home/toonlit/.cache
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8000/readyz"]
      interval: 15s
      timeout: 5s
      retries: 3
    # GPU rendering (NVIDIA Container Toolkit); remove for Mesa llvmpipe on the CPU
    # deploy:
    #   resources:
    #     reservations:
    #       devices: [{driver: nvidia, count: 1, capabilities: [gpu, graphics]}]
volumes:
  mesa-shader-cache: {}
