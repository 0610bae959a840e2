# The image of every uavswarm process: uav-world, uav-agent, uav-router, operator.
#   docker build -t uavswarm:dev .                      (agents, world, operator)
#   docker build -t uavswarm:viz --build-arg EXTRAS='[viz]' .   (+ rerun, figures)
# docker-compose.yml builds it and runs one container per process.
FROM python:3.11-slim

ARG EXTRAS=""
# The user's home (/app) and the installed package are root's: numba's cache of the
# world's compiled kernels and the agents' compiled build (core/sourcecache.py) go to a
# directory the user can write, or every world would fail to cache and compile afresh.
ENV PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    XDG_CACHE_HOME=/tmp/.cache

WORKDIR /app
COPY . /app
RUN pip install "/app${EXTRAS}" \
    && useradd --system --uid 10001 --home-dir /app uav

# deploy/ (zenoh configurations, access-control profile) stays in /app, the
# working directory, so the relative paths of docker-compose.yml resolve here.
USER 10001
CMD ["operator", "--help"]
