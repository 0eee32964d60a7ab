# The isph-washout service and engine: one image for the API and for Dask workers.
#   docker build -f docker/Dockerfile -t isph-washout .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    ISPH_HOST=0.0.0.0 \
    ISPH_DATA_DIR=/data

RUN useradd --create-home --uid 1000 isph \
    && mkdir -p /data \
    && chown isph:isph /data

WORKDIR /app
COPY pyproject.toml README.md ./
COPY engine ./engine
COPY service ./service
RUN pip install ".[service,dask]"

USER isph
VOLUME ["/data"]
EXPOSE 8000

# The API answers /health while the dispatcher runs; a scheduler it cannot reach shows as
# "degraded", which still answers 200, so the container stays up and jobs stay queued.
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD python -c "import urllib.request, sys; urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=4); sys.exit(0)"

CMD ["isph", "serve"]
