# The mapp image: mapp-coordinator, mapp-agent, mapp-tracker (and mapp) on python:3.11-slim,
# running as the non-root user `mapp` (uid/gid 10001). Build it from the repository root:
#   docker build -f deploy/Dockerfile -t mapp:latest .
# (deploy/docker-compose.yml does this for `docker compose build` / `up --build`).
# Only pip downloads anything (and apt, libgomp1 alone, where the base image lacks it): the
# project and its dependencies are installed from the checkout in the build context.
FROM python:3.11-slim

# the zenoh of the processes, equal to the router image's tag in the compose files
ARG ZENOH_VERSION=1.10.2

# NUMBA_CACHE_DIR: the compiled evaluator, built into the image below (writable at run time,
# so that a kernel compiled for another CPU can still be added to it)
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MPLBACKEND=Agg \
    MPLCONFIGDIR=/tmp/matplotlib \
    NUMBA_CACHE_DIR=/opt/mapp/numba-cache

# numba's OpenMP threading layer loads the system's libgomp: without it an agent under the ring
# evaluates its population on one thread (common/planner/threads.py). python:3.11-slim lacks
# it; deploy/offline-base.sh's stand-in brings it.
RUN ldconfig -p | grep -q 'libgomp\.so\.1' || { apt-get update \
        && apt-get install -y --no-install-recommends libgomp1 \
        && rm -rf /var/lib/apt/lists/*; }

RUN groupadd --system --gid 10001 mapp \
 && useradd --system --uid 10001 --gid mapp --home-dir /home/mapp --create-home \
        --shell /usr/sbin/nologin mapp

# the checkout: packaging metadata and the three packages (README* may be absent)
COPY pyproject.toml README* /tmp/mapp-src/
COPY common /tmp/mapp-src/common
COPY coordinator /tmp/mapp-src/coordinator
COPY agent_worker /tmp/mapp-src/agent_worker
RUN pip install /tmp/mapp-src "eclipse-zenoh==${ZENOH_VERSION}" \
 && rm -rf /tmp/mapp-src \
 && mapp scenarios >/dev/null \
 && mkdir -p /data/out /data/state \
 && chown -R mapp:mapp /data

# default zenoh client configs (deploy/zenoh/); compose mounts the same files over them
COPY deploy/zenoh/client.json5 deploy/zenoh/client-tls.json5 /etc/mapp/zenoh/

# compile once, at build time: agents load the kernels instead of each compiling them. numba
# needs to be able to write its cache folder even to read it: it belongs to `mapp` and to group
# 0 (setgid, group-writable), so that a container run with another uid in group 0 (as
# OpenShift does) can use it too.
RUN mkdir -p "$NUMBA_CACHE_DIR" && chown mapp:0 "$NUMBA_CACHE_DIR" \
 && chmod 2775 "$NUMBA_CACHE_DIR"
USER mapp
RUN python -m common.planner.warmup && chmod -R g+rwX "$NUMBA_CACHE_DIR" \
 && python -c "from common.planner import threads; raise SystemExit(threads.layer() is None)"
WORKDIR /data
# plans go to /data/out (the named volume mapp-out in deploy/docker-compose.yml), the service's
# store to /data/state (mapp-state): both belong to `mapp`, and so do the volumes made from them
CMD ["mapp-agent"]
