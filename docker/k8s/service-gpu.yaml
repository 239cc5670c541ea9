# The toonlit service on NVIDIA GPU nodes: kubectl apply -f docker/k8s/service-gpu.yaml
# (instead of service.yaml's Deployment; its Service, autoscaler and disruption budget apply
# unchanged). Needs the NVIDIA device plugin (the nvidia.com/gpu resource) and a RuntimeClass
# named "nvidia" from the NVIDIA container toolkit; the image must carry the NVIDIA EGL vendor
# library, which the toolkit mounts with NVIDIA_DRIVER_CAPABILITIES=graphics. GET /readyz then
# names the GPU as gl_renderer instead of llvmpipe.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: toonlit
  labels: {app: toonlit, accelerator: nvidia}
spec:
  replicas: 1
  selector:
    matchLabels: {app: toonlit}
  template:
    metadata:
      labels: {app: toonlit, accelerator: nvidia}
    spec:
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
            limits: {cpu: "4", memory: 3Gi, nvidia.com/gpu: 1}
      volumes:
        - name: tmp
          emptyDir: {medium: Memory, sizeLimit: 512Mi}
        - name: shader-cache
          emptyDir: {sizeLimit: 256Mi}
