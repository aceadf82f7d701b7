# Two gnrad nodes sharing one PostgreSQL queue, behind one port (nginx, :8080).
#   docker compose -f docker/compose.yaml up --build
# (No Docker engine runs on the development machines: this file is untested there.)
services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: gnrad
      POSTGRES_PASSWORD: gnrad
      POSTGRES_DB: gnrad
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "gnrad"]
      interval: 5s
      retries: 10

  node-a: &node
    build:
      context: ..
      dockerfile: docker/Dockerfile
    environment:
      GNRAD_ADDR: 0.0.0.0:8080
      GNRAD_DATABASE: postgres://gnrad:gnrad@postgres/gnrad
      GNRAD_NODE_ID: node-a
    # Healthy = ready: the node writes to the shared queue (the Dockerfile's check too).
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8080/readyz"]
      interval: 10s
      timeout: 3s
      start_period: 5s
      retries: 3
    depends_on:
      postgres:
        condition: service_healthy

  node-b:
    <<: *node
    environment:
      GNRAD_ADDR: 0.0.0.0:8080
      GNRAD_DATABASE: postgres://gnrad:gnrad@postgres/gnrad
      GNRAD_NODE_ID: node-b

  proxy:
    image: nginx:1.27-alpine
    ports:
      - "8080:8080"
    volumes:
      - ./nginx.conf:/etc/nginx/conf.d/default.conf:ro
    # Starts once both nodes can take jobs; nginx then spreads requests over them.
    depends_on:
      node-a:
        condition: service_healthy
      node-b:
        condition: service_healthy

volumes:
  pgdata:
