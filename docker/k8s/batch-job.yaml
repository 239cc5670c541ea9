# Batch rendering: kubectl apply -f docker/k8s/batch-job.yaml
#   1. the claim toonlit-scenes holds the scenes in /data/in and the renders in /data/out; its
#      pods run in parallel on any nodes, so it needs ReadWriteMany storage (NFS, CephFS, EFS,
#      Filestore...): set storageClassName to such a class of your cluster;
#   2. the Indexed Job toonlit-batch renders shard JOB_COMPLETION_INDEX of JOB_COMPLETIONS
#      (shards count from 0; keep JOB_COMPLETIONS equal to spec.completions);
#   3. the Job toonlit-batch-merge waits until every shard's manifest part is there, then joins
#      them into /data/out/manifest.json.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: toonlit-scenes
spec:
  accessModes: ["ReadWriteMany"]
  # storageClassName: nfs-client   # a ReadWriteMany class of your cluster
  resources:
    requests: {storage: 20Gi}
---
apiVersion: batch/v1
kind: Job
metadata:
  name: toonlit-batch
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 4
  backoffLimitPerIndex: 2
  maxFailedIndexes: 8
  template:
    spec:
      restartPolicy: Never
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: render
          image: toonlit:0.1.0
          command: ["toonlit"]
          args: ["batch", "/data/in", "--out", "/data/out"]
          env:
            # JOB_COMPLETION_INDEX is set by Kubernetes for Indexed Jobs
            - {name: JOB_COMPLETIONS, value: "8"}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: ["ALL"]}
          resources:
            # --jobs and llvmpipe's threads follow the CPU limit (the cgroup's quota: 2
            # here, so one job), not the node's cores (renderer/cpus.py)
            requests: {cpu: "1", memory: 1Gi}
            limits: {cpu: "2", memory: 2Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
            - {name: tmp, mountPath: /tmp}
            - {name: shader-cache, mountPath: /home/toonlit/.cache}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: toonlit-scenes}
        - name: tmp
          emptyDir: {medium: Memory, sizeLimit: 512Mi}
        - name: shader-cache
          emptyDir: {sizeLimit: 256Mi}
---
apiVersion: batch/v1
kind: Job
metadata:
  name: toonlit-batch-merge
spec:
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: merge
          image: toonlit:0.1.0
          command: ["toonlit"]
          # waits for the 8 parts (up to 24 hours), then writes /data/out/manifest.json
          args: ["batch", "--merge", "/data/out", "--wait", "86400", "--shards", "8"]
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: ["ALL"]}
          resources:
            requests: {cpu: "100m", memory: 256Mi}
            limits: {cpu: "1", memory: 1Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: toonlit-scenes}
