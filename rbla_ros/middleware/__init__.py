"""What lies under the nodes: the DDS environment, and the transports really in use.

:mod:`.environment` chooses the DDS set-up every process of the project starts with;
:mod:`.transports` reads what a process's participant really uses from the process itself.
"""
