# The paper's roll disturbance as the paper's aircraft flew it. The paper flew the public JSBSim X8
# file, whose effective aileron is the sum of both elevons where it meant their mean: twice the
# authority of Gryte's X8, which is what our model flies (the aileron acting twice as strongly: the
# q2p_bringup README's demo section). The paper's 50 % left aileron on that file is the deflection our X8 gets from
# 100 %: at 5 s, 100 % left aileron for the paper's 0.2 s, which banks our X8 about as far as 50 %
# banks the paper's. Paper: the quad's motors saturate from 5.5 s to 10 s and it departs 10 m in
# altitude (thrust-to-weight 2).
q2p_launch:
  ros__parameters:
    duration_s: 15.0
    description: "X8 trim, 0.2 s left-aileron step of 100 % at 5 s (the paper's 50 % on the public file's doubled aileron)"

scenario_player:
  ros__parameters:
    scenario: roll_disturbance
    disturbance_time_s: 5.0
    disturbance_duration_s: 0.2
    disturbance_fraction: 1.0
