# liverfx on Debian 13 (dolfinx 0.9). The install steps are the ones scripts/check-debian13 runs in a chroot,
# which is how they are tested on machines without a Docker engine.
#   docker build -t liverfx .
#   docker run --rm liverfx                                                  # the main demo, serial
#   docker run --rm liverfx mpirun -n 2 python -m liverfx.demos.insertion    # on 2 ranks
#   docker run --rm -v "$PWD/results:/opt/liverfx/results" liverfx           # keep the results
FROM debian:trixie

ENV DEBIAN_FRONTEND=noninteractive \
    OMPI_ALLOW_RUN_AS_ROOT=1 \
    OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 \
    OMPI_MCA_btl_vader_single_copy_mechanism=none \
    OMP_NUM_THREADS=1

COPY scripts/debian-packages.txt /tmp/debian-packages.txt
RUN apt-get update -q \
 && apt-get install -y -q --no-install-recommends $(grep -v '^[[:space:]]*\(#\|$\)' /tmp/debian-packages.txt) \
 && rm -rf /var/lib/apt/lists/*

COPY . /opt/liverfx
WORKDIR /opt/liverfx
RUN VENV=/opt/liverfx/.venv scripts/setup
ENV PATH=/opt/liverfx/.venv/bin:$PATH

CMD ["python", "-m", "liverfx.demos.insertion"]
