# Modular Designer: the web designer with the paper's examples.
#   docker build -t modular-designer .
#   docker run --rm -p 8080:8080 -v designer-data:/data modular-designer
# then open http://localhost:8080/ ; the design autosaves to /data/autosave.json.
FROM python:3.11-slim

WORKDIR /app
COPY pyproject.toml README.md ./
COPY designer ./designer
COPY static_meshes ./static_meshes
COPY examples ./examples
COPY schemas ./schemas
# A normal install: the wheel carries the meshes, examples and schemas inside the
# package (designer/_data/, mapped in pyproject.toml). /app/examples stays for --examples.
RUN pip install --no-cache-dir . && rm -rf build *.egg-info && designer --version

VOLUME /data
EXPOSE 8080
CMD ["designer", "serve", "--host", "0.0.0.0", "--port", "8080", "--examples", "/app/examples", "--autosave", "/data/autosave.json"]
