# liverfx on Debian 13 (dolfinx 0.9). scripts/check-docker builds this file with Debian's buildah and runs the
# demo and the test suite inside the image (CI's second leg), on machines without a Docker engine.
#   docker build -t liverfx .
#   docker run --rm liverfx                                                  # the main demo, serial
#   docker run --rm liverfx mpirun -n 2 python -m liverfx.demos.insertion    # on 2 ranks
#   docker run --rm -v "$PWD/results:/opt/liverfx/results" liverfx           # keep the results (see the README)
FROM debian:trixie

# A CA bundle for pip during the build only, where PyPI is reached through a proxy that only the build host trusts
# (scripts/check-docker mounts the host's bundle there); empty: pip's own certificates. Nothing of it stays in the
# image.
ARG PIP_CERT=

ENV DEBIAN_FRONTEND=noninteractive \
    OMP_NUM_THREADS=1 \
    OMPI_ALLOW_RUN_AS_ROOT=1 \
    OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 \
    OMPI_MCA_btl=self,sm \
    OMPI_MCA_btl_sm_single_copy_mechanism=none \
    OMPI_MCA_btl_vader_single_copy_mechanism=none

COPY scripts/debian-packages.txt /tmp/debian-packages.txt
RUN apt-get update -q \
 && apt-get install -y -q --no-install-recommends $(grep -v '^[[:space:]]*\(#\|$\)' /tmp/debian-packages.txt) \
 && apt-get clean \
 && rm -rf /var/lib/apt/lists/* /tmp/debian-packages.txt

COPY . /opt/liverfx
WORKDIR /opt/liverfx
RUN if [ -n "$PIP_CERT" ]; then export PIP_CERT; else unset PIP_CERT; fi \
 && PIP_NO_CACHE_DIR=1 VENV=/opt/liverfx/.venv scripts/setup \
 && useradd --create-home --uid 1000 --user-group liverfx \
 && mkdir -p results \
 && chown -R liverfx:liverfx /opt/liverfx
ENV PATH=/opt/liverfx/.venv/bin:$PATH
USER liverfx

CMD ["python", "-m", "liverfx.demos.insertion"]
