import os, time, torch, torch.distributed as dist, torch.multiprocessing as mp
def run(rank):
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT="29517")
    torch.set_num_threads(1)
    dist.init_process_group("gloo", rank=rank, world_size=2)
    big = torch.zeros(3_950_000)
    small = torch.zeros(2 * 256 + 1)
    for t, n in ((big, 20), (small, 200)):
        dist.barrier(); t0 = time.perf_counter()
        for _ in range(n): dist.all_reduce(t)
        dt = (time.perf_counter() - t0) / n
        if rank == 0: print(f"all_reduce of {t.numel()*4/1e6:.1f} MB: {dt*1000:.2f} ms")
    dist.destroy_process_group()
if __name__ == "__main__":
    mp.spawn(run, nprocs=2)
