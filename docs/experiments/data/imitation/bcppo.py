"""BC (bc.py, run in-process) then PPO-RAJS from the BC networks; prints metrics; saves policies."""
import os, sys, time, csv
exec(open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "bc.py")).read())
beta0 = float(os.environ.get("BETA0", 0.3)); warm = int(os.environ.get("WARM", 5)); total = float(os.environ.get("STEPS", 20e6))
tr.beta = beta0
for p in tr.agent.actor_mean.parameters():
    p.requires_grad_(False)
tr.agent.actor_logstd.requires_grad_(False)
t0 = time.time(); s0 = tr.global_step
out = open("bcppo.csv", "w"); w = None
while tr.global_step < total:
    if tr.iteration == warm:
        for p in tr.agent.actor_mean.parameters():
            p.requires_grad_(True)
        tr.agent.actor_logstd.requires_grad_(True)
    m = tr.iterate()
    if w is None:
        w = csv.DictWriter(out, fieldnames=list(m)); w.writeheader()
    w.writerow(m); out.flush()
    if tr.iteration % 5 == 0:
        print(f"it {tr.iteration} step {tr.global_step:,} P {m['charts/success_rate']:.3f} beta {tr.beta:.3f} ep_succ {m['charts/episode_success']:.3f} landed {m['charts/landed']:.3f} guided {m['charts/guided_s']:.1f} SPS {m['charts/SPS']:.0f} {time.time()-t0:.0f}s", flush=True)
    if tr.iteration % 40 == 0:
        pf.save(tr.policy("bcppo"), f"bcppo-{tr.global_step//1000000}M.pt")
pf.save(tr.policy("bcppo"), "bcppo-final.pt")
