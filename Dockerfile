FROM python:3.11-slim
ENV PIP_NO_CACHE_DIR=1 MUJOCO_GL=egl
WORKDIR /app
# Dependency layer first, cached while the source changes.  CPU torch from PyTorch's CPU index.
COPY pyproject.toml README.md ./
RUN mkdir imitate && echo '__version__ = "0.1.0"' > imitate/__init__.py \
 && pip install --index-url https://download.pytorch.org/whl/cpu torch==2.13.0 \
 && pip install . && pip uninstall -y imitate
COPY imitate ./imitate
RUN pip install --no-deps .
WORKDIR /work
ENTRYPOINT ["imitate"]
