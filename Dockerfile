# cfrl in a container: `docker build -t cfrl . && docker run --rm cfrl sim fly helix`
# To reach a Crazyradio, run with --device /dev/bus/usb (and a udev rule on the host).
FROM python:3.11-slim

ENV PIP_NO_CACHE_DIR=1 PYTHONDONTWRITEBYTECODE=1 MPLBACKEND=Agg
RUN apt-get update \
    && apt-get install -y --no-install-recommends gcc g++ libusb-1.0-0 \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/cfrl
# Pass --build-arg TORCH_INDEX=<PyTorch's CPU wheel index> for a small image; without it
# pip takes torch from the default index (a CUDA build of several GB).
ARG TORCH_INDEX=""
RUN if [ -n "$TORCH_INDEX" ]; then pip install torch==2.13.0 --index-url "$TORCH_INDEX"; \
    else pip install torch==2.13.0; fi
COPY pyproject.toml README.md LICENSE ./
COPY cfrl ./cfrl
COPY policies ./policies
RUN pip install . && useradd -m pilot && mkdir -p /work && chown pilot /work
USER pilot
WORKDIR /work
ENV CFRL_POLICIES=/opt/cfrl/policies
ENTRYPOINT ["cfrl"]
CMD ["--help"]
