# The toonlit service: kubectl apply -f docker/k8s/service.yaml
# (GPU nodes: docker/k8s/service-gpu.yaml instead of the Deployment here)
# The image comes from your registry: replace toonlit:0.1.0 with its name there.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: toonlit
  labels: {app: toonlit}
spec:
  replicas: 2
  selector:
    matchLabels: {app: toonlit, accelerator: none}
  template:
    metadata:
      labels: {app: toonlit, accelerator: none}
    spec:
      # the preStop pause, then TOONLIT_SHUTDOWN_GRACE's drain, then room to exit
      terminationGracePeriodSeconds: 30
      # the "restricted" Pod Security Standard: non-root, no privilege escalation, every
      # capability dropped, the runtime's seccomp profile, a read-only root file system
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile: {type: RuntimeDefault}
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
            - {name: TOONLIT_SHUTDOWN_GRACE, value: "10"}
            # one request's decoding (see resources below and docs/service.md, Hostile input and memory)
            - {name: TOONLIT_REQUEST_MEMORY_BYTES, value: "1610612736"}
            # the process budget (docs/service.md): the 4Gi limit less the 512Mi memory-backed /tmp
            # and 1Gi for what is never charged (interpreter, GL, answer cache, glibc's kept heap)
            - {name: TOONLIT_MEMORY_BYTES, value: "2684354560"}
            # the decoder's temporary files go to the /tmp volume, never /dev/shm (64 MiB)
            - {name: TOONLIT_TMPDIR, value: /tmp}
            # the names clients reach the pods by: the Service's, and your Ingress host's
            # (probes are answered whatever their Host)
            - name: TOONLIT_ALLOWED_HOSTS
              value: "toonlit,toonlit.default,toonlit.default.svc,toonlit.default.svc.cluster.local,localhost"
          lifecycle:
            # endpoints are removed while the pod already stops: keep serving a few seconds
            # so that connections made just after SIGTERM are not reset
            preStop:
              sleep: {seconds: 5}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: ["ALL"]}
          volumeMounts:
            # the only writable places: temporary files (texture decoding) and Mesa's
            # on-disk shader cache, kept across container restarts within the pod
            - {name: tmp, mountPath: /tmp}
            - {name: mesa-shader-cache, mountPath: /home/toonlit/.cache}
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            initialDelaySeconds: 2
            periodSeconds: 5
            # /healthz took 1.7 s during a 4096x4096 render on a busy 2-core machine: the
            # default 1 s would fail a busy pod
            timeoutSeconds: 5
            failureThreshold: 3
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            initialDelaySeconds: 10
            periodSeconds: 15
            timeoutSeconds: 5
            failureThreshold: 4
          resources:
            # one GL worker renders at a time: one core renders, one serves HTTP and encodes.
            # Memory: idle about 250 MiB with the two decode processes; one request's
            # decoding is held to TOONLIT_REQUEST_MEMORY_BYTES (1.5 GiB) before it allocates,
            # and the largest render the default limits allow (4096x4096, every image) peaks
            # at about 1.6 GiB (docs/service.md, Hostile input and memory); the next request decodes while the previous
            # one draws, and the answer cache holds 64 MiB: hence 4 GiB
            requests: {cpu: "2", memory: 1Gi}
            limits: {cpu: "2", memory: 4Gi}
      volumes:
        - name: tmp
          emptyDir: {medium: Memory, sizeLimit: 512Mi}
        - name: mesa-shader-cache
          emptyDir: {sizeLimit: 256Mi}
---
apiVersion: v1
kind: Service
metadata:
  name: toonlit
  labels: {app: toonlit}
spec:
  selector: {app: toonlit}
  ports:
    - {name: http, port: 80, targetPort: http}
---
# Scales the CPU Deployment by CPU (the GPU Deployment has its own: service-gpu.yaml): a rendering pod is CPU-bound (llvmpipe). To scale by queue
# depth instead, expose toonlit_queue_depth (GET /metrics) through the Prometheus adapter as a
# Pods metric and target an average of about 2 waiting renders a pod.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: toonlit
spec:
  scaleTargetRef: {apiVersion: apps/v1, kind: Deployment, name: toonlit}
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target: {type: Utilization, averageUtilization: 70}
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 300
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: toonlit
spec:
  minAvailable: 1
  selector:
    matchLabels: {app: toonlit, accelerator: none}
