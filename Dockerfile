# Companion app image. Runs `companion` (default: fly a scenario's mission against an autopilot
# that sends MAVLink to UDP 14540, as PX4's onboard/offboard link does).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 MAVLINK20=1
WORKDIR /app

# pybullet ships manylinux wheels; g++ is only needed where a wheel is missing for the platform.
RUN apt-get update && apt-get install -y --no-install-recommends g++ \
    && rm -rf /var/lib/apt/lists/*

COPY pyproject.toml README.md ./
COPY companion ./companion
COPY sitl_shim ./sitl_shim
COPY scenario_schema ./scenario_schema
RUN pip install --no-cache-dir .

COPY config ./config
COPY missions ./missions

EXPOSE 14540/udp
ENTRYPOINT ["companion"]
CMD ["run", "missions/demo.yaml", "--listen", "0.0.0.0:14540", "--out", "/app/runs/flight"]
