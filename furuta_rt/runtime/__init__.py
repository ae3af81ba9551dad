"""The running system: the supervisor and its state machine, the real-time
thread start, the run logs and their drain thread, the control socket server,
the daemon process, its client, directories and sd_notify."""
