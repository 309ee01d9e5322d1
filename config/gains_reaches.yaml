# Gain set "reaches", written by `ptc gains` (ptc_controller/gains.py).
name: reaches
provenance: 'derived by `ptc gains` from |psi| <= L, |psi''| <= M per coordinate, b in [0.8, 1], margin
  1.1; other gains from the "derived" set; bounds covered: False'
derivation:
  condition: 'Moreno & Osorio 2012 (IEEE TAC 57(4)) for s'' = b w + psi, b in [b_min, 1] constant, delta1
    = 0, delta2 = M = max|psi''|: k2 > (3 M + 2 M^2 / (b_min k1)^2) / b_min; plus (heuristic, ours) k2
    >= 4 L / (b_min t_s)'
  margin: 1.1
  b_min: 0.8
  b_min_reason: controller model = model_scale x every inertial parameter -> b = model_scale exactly (gains.py
    docstring)
  k1_rule: max(1.5 sqrt(M) / b_min, base k1)
  L:
  - 8.778961
  - 2.897908
  - 6.919386
  - 22.064374
  - 23.210612
  - 6.660535
  M:
  - 15.693408
  - 7.771277
  - 13.516495
  - 34.420837
  - 30.074238
  - 17.256542
  k2_lower_bound:
  - 73.882204
  - 32.82837
  - 61.83771
  - 167.323512
  - 146.194214
  - 82.887582
  coordinates:
  - x
  - y
  - z
  - qx
  - qy
  - qz
  source:
    reaches: '12 seeded random reaches (tools/sweep.make_problems, seed 1000: start and goal configurations
      with the arm outside its buffers, goal = FK), in-process World + controller (reach goal_aware, goal
      at t = 0, t_s = 4 s, 6 s recorded), model scale 0.8, disturbance PaperDisturbance(2.0, (1,1,1)),
      base gains derived'
    measurement: 'as for a single run, per reach; the bounds of a round are the maxima over the reaches
      that converged in it (bounds_from_reaches; M_all_reaches: over every reach)'
    iterations:
    - iteration: 0
      k1:
      - 8.0
      - 8.0
      - 8.0
      - 8.0
      - 9.783125
      - 8.0
      k2:
      - 42.105681
      - 7.461756
      - 43.620973
      - 13.143819
      - 145.573016
      - 13.819912
      reaches: 12
      converged_tf: 4
      bounds_from_reaches:
      - 0
      - 1
      - 9
      - 10
      e_p_tf_m: 0.037242923411992285
      e_Q_tf: 0.5786946249990174
      clamped_periods: 0
      regular_fraction_min: 0.386
      L_measured:
      - 8.779
      - 2.8979
      - 6.9194
      - 22.0644
      - 23.2106
      - 6.6605
      M_measured:
      - 15.6934
      - 7.7713
      - 13.5165
      - 34.4208
      - 30.0742
      - 17.2565
      M_all_reaches:
      - 39879.709
      - 52845.7782
      - 27582.6528
      - 91372.365
      - 127695.591
      - 23062.7717
      b_identified:
      - 0.7891
      - 0.7811
      - 0.8002
      - 0.7429
      - 0.795
      - 0.7443
      b_fit_r2:
      - 0.992
      - 0.9825
      - 0.9937
      - 0.9342
      - 0.9987
      - 0.9001
    - iteration: 1
      k1:
      - 8.0
      - 8.0
      - 8.0
      - 11.000489
      - 10.282497
      - 8.0
      k2:
      - 81.270424
      - 36.111207
      - 68.021482
      - 184.055864
      - 160.813636
      - 91.176341
      reaches: 12
      converged_tf: 11
      bounds_from_reaches:
      - 0
      - 1
      - 2
      - 3
      - 4
      - 5
      - 6
      - 7
      - 9
      - 10
      - 11
      e_p_tf_m: 1.1418396754088164e-05
      e_Q_tf: 0.5234579841785388
      clamped_periods: 0
      regular_fraction_min: 0.2263
      L_measured:
      - 12.3405
      - 9.5067
      - 10.3104
      - 35.968
      - 35.3951
      - 23.7486
      M_measured:
      - 22.0397
      - 13.8594
      - 27.1799
      - 84.6404
      - 40.77
      - 29.0192
      M_all_reaches:
      - 1459.0497
      - 791.918
      - 341.8408
      - 3223.3638
      - 1878.3683
      - 1248.3195
      b_identified:
      - 0.7934
      - 0.7716
      - 0.7841
      - 0.7827
      - 0.7927
      - 0.7869
      b_fit_r2:
      - 0.9966
      - 0.9693
      - 0.9844
      - 0.9821
      - 0.9963
      - 0.9867
      covered_with_margin:
      - false
      - false
      - false
      - false
      - false
      - false
      achieved_margin:
      - 0.724
      - 0.567
      - 0.463
      - 0.335
      - 0.75
      - 0.569
    - iteration: 2
      k1:
      - 8.802456
      - 8.0
      - 9.775196
      - 17.250036
      - 11.972131
      - 10.100524
      k2:
      - 117.851028
      - 70.066408
      - 145.337161
      - 452.59079
      - 218.006089
      - 155.172051
      reaches: 12
      converged_tf: 11
      bounds_from_reaches:
      - 0
      - 1
      - 2
      - 3
      - 4
      - 5
      - 6
      - 7
      - 9
      - 10
      - 11
      e_p_tf_m: 2.0261643128081174e-05
      e_Q_tf: 0.5227353131528409
      clamped_periods: 0
      regular_fraction_min: 0.2287
      L_measured:
      - 12.3435
      - 9.5082
      - 10.3168
      - 35.9896
      - 35.396
      - 23.7581
      M_measured:
      - 45.9722
      - 34.3894
      - 27.4637
      - 92.1239
      - 60.5842
      - 38.1662
      M_all_reaches:
      - 2634.936
      - 3070.4553
      - 846.9632
      - 9740.6061
      - 7057.8013
      - 4556.4402
      b_identified:
      - 0.7953
      - 0.7922
      - 0.7942
      - 0.7945
      - 0.7942
      - 0.7954
      b_fit_r2:
      - 0.9983
      - 0.9955
      - 0.9988
      - 0.9967
      - 0.9981
      - 0.9992
    bounds_covered: false
    stopped: 'round 2 converged 11 reaches, no more than round 1: round 1''s gains kept'
    b_identified_min: 0.7716
    covered_with_identified_b_no_margin: false
    achieved_margin_final:
    - 0.724
    - 0.567
    - 0.463
    - 0.335
    - 0.75
    - 0.569
  command: ptc gains --from-reaches 12 --base derived --name reaches --iterations 6
  git_revision: 1f4da8b
k_fr: 30.0
k1:
- 8.0
- 8.0
- 8.0
- 11.000489
- 10.282497
- 8.0
k2:
- 81.270424
- 36.111207
- 68.021482
- 184.055864
- 160.813636
- 91.176341
tbg_degree: 5
kp_limit: 50.0
kd_limit: 40.0
buffer_fraction: 0.1
ramp_fraction: 0.5
pd_kp: 5.0
pd_kd: 4.5
posture_kp: 25.0
posture_kd: 10.0
posture_reference: start
path_kp: 1200.0
path_kd: 60.0
path_ki: 8000.0
damping_threshold: 0.001
antiwindup_time: 0.05
