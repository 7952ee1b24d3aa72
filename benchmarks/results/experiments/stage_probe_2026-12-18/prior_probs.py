import sys, numpy as np, torch as th
sys.path.insert(0, "/work/main/benchmarks")
import stage_probe
from sb3_extract.library import SkillLibrary
from sb3_extract.algos.prior_sac.policies import SkillPolicy, skill_storage_space
from sb3_extract.envs.kitchen import TARGET_TASKS, KitchenTaskEnv
from sb3_extract.wrapper import SkillEnvWrapper
from sb3_extract.algos import PriorSAC
th.set_num_threads(1)
for lib_path in ["/work/bench/cache/library_extract_396b77f3bc/final_library", "/work/bench/cache/library_extract_6f77c51839/final_library"]:
    lib = SkillLibrary.load(lib_path, device="cpu")
    env = SkillEnvWrapper(KitchenTaskEnv(tasks=TARGET_TASKS, max_episode_steps=None), lib)
    pol = SkillPolicy(env.observation_space, skill_storage_space(lib), lambda _: 0.0, library=lib)
    for name, states in [("expert", stage_probe.expert_starts(2, 8, 30000)),
                         ("policy90k", stage_probe.model_starts(PriorSAC.load("/work/bench/models/s1_model_90000.zip", env=env, device="cpu"), env, 2, 1, 30000)) if "396" in lib_path else ("policy90k", [])]:
        P = []
        for st, _ in states:
            obs, _ = env.reset(options={"sim_state": st})
            with th.no_grad():
                P.append(pol.prior(pol.obs_to_tensor(obs[None])[0]).probs[0].numpy())
        if P: print(lib_path.split("/")[-2], name, np.round(np.mean(P, 0), 3))
