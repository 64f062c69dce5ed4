# Prometheus scrape config for fdi-monitor (merge into /etc/prometheus/prometheus.yml).
# The daemon exports on 127.0.0.1 by default (metrics.listen / --metrics); run Prometheus on the
# companion computer, or expose the port through an SSH tunnel / VPN rather than on 0.0.0.0.
global:
  scrape_interval: 5s
  evaluation_interval: 5s

scrape_configs:
  - job_name: fdi-monitor
    scrape_interval: 2s
    static_configs:
      - targets: ["127.0.0.1:9108"]
        labels:
          vehicle: "hexa-1"
