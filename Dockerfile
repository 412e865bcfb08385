# Flight app image: `companion run` and `companion check` only (no simulator, no plotting; those are the
# `sim` extra). Flies a mission against an autopilot that sends MAVLink to UDP 14540, as PX4's
# onboard/offboard link does. The wheels of every dependency are prebuilt: no compiler in the image.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
WORKDIR /app

COPY pyproject.toml README.md constraints.txt ./
COPY companion ./companion
COPY sitl_shim ./sitl_shim
COPY scenario_schema ./scenario_schema
RUN pip install -c constraints.txt .

COPY config ./config
COPY missions ./missions

EXPOSE 14540/udp
ENTRYPOINT ["companion"]
CMD ["run", "missions/flight/px4_hover.yaml", "--listen", "0.0.0.0:14540", "--out", "/app/runs/flight"]
