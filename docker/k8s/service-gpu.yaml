# The toonlit service on NVIDIA GPU nodes: kubectl apply -f docker/k8s/service-gpu.yaml
# (beside or instead of service.yaml's Deployment: service.yaml's Service reaches these pods too,
# and this file brings their own autoscaler and disruption budget, which fit one GPU replica). Needs the NVIDIA device plugin (the nvidia.com/gpu resource) and a RuntimeClass
# named "nvidia" from the NVIDIA container toolkit; the image must carry the NVIDIA EGL vendor
# library, which the toolkit mounts with NVIDIA_DRIVER_CAPABILITIES=graphics. GET /readyz then
# names the GPU as gl_renderer instead of llvmpipe.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: toonlit-gpu
  labels: {app: toonlit, accelerator: nvidia}
spec:
  replicas: 1
  selector:
    matchLabels: {app: toonlit, accelerator: nvidia}
  template:
    metadata:
      labels: {app: toonlit, accelerator: nvidia}
    spec:
      terminationGracePeriodSeconds: 30
      runtimeClassName: nvidia
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile: {type: RuntimeDefault}
      tolerations:
        - {key: nvidia.com/gpu, operator: Exists, effect: NoSchedule}
      containers:
        - name: toonlit
          image: toonlit:0.1.0
          command: ["toonlit"]
          args: ["serve", "--host", "0.0.0.0", "--port", "8000"]
          ports:
            - {name: http, containerPort: 8000}
          env:
            - {name: NVIDIA_DRIVER_CAPABILITIES, value: "graphics,compute,utility"}
            - {name: TOONLIT_QUEUE_SIZE, value: "32"}
            - {name: TOONLIT_RENDER_TIMEOUT, value: "60"}
            - {name: TOONLIT_SHUTDOWN_GRACE, value: "10"}
            - {name: TOONLIT_REQUEST_MEMORY_BYTES, value: "1610612736"}
            # the process budget (docs/service.md): the 4Gi limit less the 512Mi memory-backed /tmp
            # and 1Gi for what is never charged (interpreter, GL, answer cache, glibc's kept heap)
            - {name: TOONLIT_MEMORY_BYTES, value: "2684354560"}
            - {name: TOONLIT_TMPDIR, value: /tmp}
            - name: TOONLIT_ALLOWED_HOSTS
              value: "toonlit,toonlit.default,toonlit.default.svc,toonlit.default.svc.cluster.local,localhost"
          lifecycle:
            preStop:
              sleep: {seconds: 5}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: ["ALL"]}
          volumeMounts:
            - {name: tmp, mountPath: /tmp}
            - {name: shader-cache, mountPath: /home/toonlit/.cache}
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            initialDelaySeconds: 2
            periodSeconds: 5
            timeoutSeconds: 5
            failureThreshold: 3
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            initialDelaySeconds: 10
            periodSeconds: 15
            timeoutSeconds: 5
            failureThreshold: 4
          resources:
            requests: {cpu: "2", memory: 1Gi}
            # as service.yaml's: one request's decoding budget beside the largest render
            limits: {cpu: "4", memory: 4Gi, nvidia.com/gpu: 1}
      volumes:
        - name: tmp
          emptyDir: {medium: Memory, sizeLimit: 512Mi}
        - name: shader-cache
          emptyDir: {sizeLimit: 256Mi}
---
# One GPU replica, scaled out by CPU (the host's work around the GPU's draws: decoding and
# encoding) when more GPU nodes are free
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: toonlit-gpu
spec:
  scaleTargetRef: {apiVersion: apps/v1, kind: Deployment, name: toonlit-gpu}
  minReplicas: 1
  maxReplicas: 4
  metrics:
    - type: Resource
      resource:
        name: cpu
        target: {type: Utilization, averageUtilization: 70}
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 300
---
# With one replica, minAvailable 1 would block every node drain: allow one pod down at a time
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: toonlit-gpu
spec:
  maxUnavailable: 1
  selector:
    matchLabels: {app: toonlit, accelerator: nvidia}
