# The API, a Dask scheduler and two Dask workers sharing one volume for the job store
# and the results. Tokens are required: the API listens on all interfaces.
#   ISPH_TOKENS=alice:$(openssl rand -hex 24) docker compose -f docker/compose.yaml up --build
name: isph-washout

x-image: &image
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: isph-washout:latest

services:
  scheduler:
    <<: *image
    command: ["dask", "scheduler", "--port", "8786", "--dashboard-address", ":8787"]
    ports:
      - "8787:8787"
    healthcheck:
      test: ["CMD", "python", "-c", "import socket; socket.create_connection(('127.0.0.1', 8786), 2)"]
      interval: 10s
      retries: 5

  worker:
    <<: *image
    command: ["dask", "worker", "tcp://scheduler:8786", "--nthreads", "1", "--nworkers", "1"]
    deploy:
      replicas: 2
    volumes:
      - isph-data:/data
    depends_on:
      scheduler:
        condition: service_healthy
    healthcheck:
      disable: true

  api:
    <<: *image
    environment:
      ISPH_EXECUTOR: dask
      ISPH_SCHEDULER_ADDRESS: tcp://scheduler:8786
      ISPH_DATA_DIR: /data
      ISPH_TOKENS: ${ISPH_TOKENS:?set ISPH_TOKENS=owner:token (see isph token)}
    ports:
      - "8000:8000"
    volumes:
      - isph-data:/data
    depends_on:
      scheduler:
        condition: service_healthy

volumes:
  isph-data:
