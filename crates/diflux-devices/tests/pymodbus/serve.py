"""Serving a pymodbus context on a free loopback port, shared by the peer scripts: prints
"listening PORT" once the port accepts connections, then serves until killed."""

import asyncio
import socket

from pymodbus.server import ModbusTcpServer


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def serve(context):
    port = free_port()
    server = ModbusTcpServer(context, address=("127.0.0.1", port))
    task = asyncio.create_task(server.serve_forever())
    # Tell the test only once the port accepts connections.
    for _ in range(200):
        try:
            _, writer = await asyncio.open_connection("127.0.0.1", port)
            writer.close()
            break
        except OSError:
            await asyncio.sleep(0.02)
    print(f"listening {port}", flush=True)
    await task
