# Batch rendering as an Indexed Job: each pod renders shard JOB_COMPLETION_INDEX of
# JOB_COMPLETIONS (keep it equal to spec.completions), writing into the shared volume; then
#   kubectl run merge --rm -i --image toonlit:0.1.0 -- batch --merge /data/out
# (or any pod with the volume) joins the manifest parts.
apiVersion: batch/v1
kind: Job
metadata:
  name: toonlit-batch
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 4
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: render
          image: toonlit:0.1.0
          command: ["toonlit"]
          args: ["batch", "/data/in", "--out", "/data/out"]
          env:
            # JOB_COMPLETION_INDEX is set by Kubernetes for Indexed Jobs
            - {name: JOB_COMPLETIONS, value: "8"}
          resources:
            requests: {cpu: "1", memory: 1Gi}
            limits: {cpu: "2", memory: 2Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: toonlit-scenes
