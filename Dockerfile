# Modular Designer: the web designer with the paper's examples.
#   docker build -t modular-designer .
#   TOKEN=$(python3 -c 'import secrets; print(secrets.token_urlsafe(16))')
#   docker run --rm -p 8080:8080 -e MODULAR_DESIGNER_TOKEN=$TOKEN -v designer-data:/data modular-designer
# then open http://localhost:8080/?token=$TOKEN (the address with its token; the container listens
# on every address, so the designer requires one: without -e it makes a random one and prints the
# address with it, see `docker logs`). The design autosaves to /data/autosave.json.
# --cpus N / --cpuset-cpus limit the Explore tab's workers (one less than the CPUs the container may use).
FROM python:3.11-slim

# A user of its own owns /data (the autosave) and the numba cache; the designer never runs as root.
RUN useradd --create-home --uid 1000 --shell /usr/sbin/nologin designer \
    && mkdir /data && chown designer:designer /data

WORKDIR /app
COPY pyproject.toml README.md ./
COPY designer ./designer
COPY static_meshes ./static_meshes
COPY examples ./examples
COPY schemas ./schemas
# A normal install: the wheel carries the meshes, examples and schemas inside the
# package (designer/_data/, mapped in pyproject.toml). /app/examples stays for --examples.
RUN pip install --no-cache-dir . && rm -rf build *.egg-info && designer --version

USER designer
# The compiled FK kernels are built into the image (numba's cache, in a folder the user owns), so the
# first fk, check or search of a container does not compile them (seconds) but loads them.
ENV NUMBA_CACHE_DIR=/home/designer/.cache/numba
RUN designer fk fig3b_ring > /dev/null && designer check fig4_two_chain > /dev/null \
    && test -n "$(ls $NUMBA_CACHE_DIR)"

VOLUME /data
EXPOSE 8080
# Healthy while the designer answers HTTP at all (a 403 without the token counts: it is up); Python,
# as the slim image has no curl.
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 CMD ["python", "-c", "import os, sys, urllib.error, urllib.request\ntoken = os.environ.get('MODULAR_DESIGNER_TOKEN')\nurl = 'http://127.0.0.1:8080/' + ('?token=' + token if token else '')\ntry:\n    urllib.request.urlopen(url, timeout=4)\nexcept urllib.error.HTTPError as e:\n    sys.exit(0 if e.code < 500 else 1)\nexcept Exception:\n    sys.exit(1)\n"]
CMD ["designer", "serve", "--host", "0.0.0.0", "--port", "8080", "--examples", "/app/examples", "--autosave", "/data/autosave.json"]
