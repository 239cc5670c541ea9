# The toonlit service: kubectl apply -f docker/k8s/service.yaml
apiVersion: apps/v1
kind: Deployment
metadata:
  name: toonlit
  labels: {app: toonlit}
spec:
  replicas: 2
  selector:
    matchLabels: {app: toonlit}
  template:
    metadata:
      labels: {app: toonlit}
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      containers:
        - name: toonlit
          image: toonlit:0.1.0
          command: ["toonlit"]
          args: ["serve", "--host", "0.0.0.0", "--port", "8000"]
          ports:
            - {name: http, containerPort: 8000}
          env:
            - {name: TOONLIT_QUEUE_SIZE, value: "32"}
            - {name: TOONLIT_RENDER_TIMEOUT, value: "60"}
          volumeMounts:
            # Mesa's on-disk shader cache, kept across container restarts within the pod
            - {name: mesa-shader-cache, mountPath: /home/toonlit/.cache}
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            initialDelaySeconds: 2
            periodSeconds: 5
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            initialDelaySeconds: 10
            periodSeconds: 15
          resources:
            # one GL worker renders at a time: one core renders, one serves HTTP and encodes.
            # Memory: idle about 180 MiB; the largest requests the default limits allow peaked
            # at 1.6 GiB (4096x4096, reference accuracy at the pixel rate, all 7 images) and
            # 1.3 GiB (the same in hardware accuracy), a dump over TOONLIT_MAX_DUMP_VALUES
            # (11.8M numbers) at +0.5 GiB; the next request draws while the previous one
            # encodes, hence 3 GiB
            requests: {cpu: "2", memory: 1Gi}
            limits: {cpu: "2", memory: 3Gi}
      volumes:
        - {name: mesa-shader-cache, emptyDir: {}}
---
apiVersion: v1
kind: Service
metadata:
  name: toonlit
spec:
  selector: {app: toonlit}
  ports:
    - {name: http, port: 80, targetPort: http}
