//! Times the GPU radix sort and cell ranges and checks them against the CPU at sizes up
//! to and past the 65 535-workgroup dispatch limit (16.8 M keys with 256 per workgroup).
//! Prints CSV: adapter, n, workgroups, sort_ms, ranges_ms, equal_to_cpu.
//!   usage: sort_bench [N ...]   (default 1e5 1e6 4e6 17e6)

use iisph_gpu::{CellRangesGpu, GpuContext, RadixSort};
use std::time::Instant;

fn main() {
    let sizes: Vec<u32> = std::env::args().skip(1).map(|a| a.parse::<f64>().expect("sizes are numbers") as u32).collect();
    let sizes = if sizes.is_empty() { vec![100_000, 1_000_000, 4_000_000, 17_000_000] } else { sizes };
    let ctx = match GpuContext::new() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(4);
        }
    };
    let key_count = 1u32 << 21;
    println!("adapter,n,workgroups,sort_ms,ranges_ms,equal_to_cpu");
    for n in sizes {
        let mut state = 0x2545_f491_u32;
        let keys: Vec<u32> = (0..n)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                state % key_count
            })
            .collect();
        let values: Vec<u32> = (0..n).collect();
        let sorter = RadixSort::new(&ctx, n, u32::MAX).expect("sorter");
        let ranges = CellRangesGpu::new(&ctx, &sorter.keys, n, key_count, u32::MAX);
        // Correctness once.
        let (gk, gv) = sorter.sort(&ctx, &keys, &values).expect("sort");
        let mut pairs: Vec<u64> = keys.iter().enumerate().map(|(i, &k)| (k as u64) << 32 | i as u64).collect();
        pairs.sort_unstable();
        let equal = gk.iter().zip(&gv).zip(&pairs).all(|((&k, &v), &p)| k == (p >> 32) as u32 && v == p as u32);
        // Timing: re-sort the (now sorted) buffers, 10 times, wall clock around submit + wait.
        let time = |f: &dyn Fn(&mut wgpu::CommandEncoder)| {
            let mut best = f64::MAX;
            for _ in 0..10 {
                let mut e = ctx.device.create_command_encoder(&Default::default());
                f(&mut e);
                let t = Instant::now();
                ctx.queue.submit([e.finish()]);
                ctx.device.poll(wgpu::PollType::wait_indefinitely()).expect("poll");
                best = best.min(t.elapsed().as_secs_f64() * 1e3);
            }
            best
        };
        let sort_ms = time(&|e| sorter.encode(e, None));
        let ranges_ms = time(&|e| ranges.encode(e, None));
        println!("{},{n},{},{sort_ms:.3},{ranges_ms:.3},{equal}", ctx.adapter_name(), n.div_ceil(256));
    }
}
