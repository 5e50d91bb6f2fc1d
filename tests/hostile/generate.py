#!/usr/bin/env python3
"""Writes the hostile scenario corpus (tests/hostile/) from the shipped scenarios: every file
breaks one rule, and its second line says what the one-line error must contain. Run it from
anywhere: python3 tests/hostile/generate.py. tests/hostile_inputs.rs runs the corpus."""
import os, re
from pathlib import Path

here = Path(__file__).resolve().parent
os.chdir(here)
shipped = here.parent.parent / 'scenarios'
S5 = open(shipped / 's05_two_wmm_bar.toml').read()
S1 = open(shipped / 's01_unicycle_circle.toml').read()
S3 = open(shipped / 's03_unicycles_head_on.toml').read()
body5 = S5[S5.index('id = '):]
body1 = S1[S1.index('id = '):]
body3 = S3[S3.index('id = '):]
files = {}
def put(name, expect, text, why):
    files[name] = f"# {why}\n# expect: {expect}\n" + text
def sub(base, old, new, count=1):
    assert old in base, old
    return base.replace(old, new, count)
# syntax and types
put('syntax_empty.toml', 'missing field `id`', '', 'an empty file (comments only)')
put('syntax_prose.toml', ':3', 'this is not a scenario\n', 'prose, not TOML')
put('syntax_unclosed_table.toml', ':8: unclosed table', body1.replace('[plant]', '[plant', 1), 'a table header without its bracket')
put('syntax_unclosed_string.toml', ':3: field `id`', body1.replace('"S1"', '"S1', 1), 'a string without its closing quote')
put('syntax_duplicate_key.toml', 'field `period`: duplicate key', sub(body1, 'period = 0.001', 'period = 0.001\nperiod = 0.002'), 'the same key twice')
put('syntax_newline_in_key.toml', 'unknown field `a\\nb`', sub(body1, 'period = 0.001', 'period = 0.001\n"a\\nb" = 1'), 'a newline inside a quoted key')
put('syntax_escape_in_kind.toml', 'unknown variant `\\u{1b}[2J`', sub(body1, 'kind = "unicycles"', 'kind = "\\u001b[2J"'), 'a terminal escape inside a kind')
put('syntax_nul_byte.toml', 'field `id`: invalid basic string', 'id = "a\x00b"\n', 'a NUL inside a string')
put('type_period_string.toml', 'field `period`: invalid type: string "fast", expected f64', sub(body1, 'period = 0.001', 'period = "fast"'), 'a string where a number belongs')
put('type_duration_bool.toml', 'field `duration`: invalid type: boolean `true`, expected f64', sub(body1, 'duration = 60.0', 'duration = true'), 'a boolean where a number belongs')
put('type_agents_number.toml', 'field `agents`', re.sub(r'\[\[agents\]\][\s\S]*?(?=\[criteria\])', '', body1).replace('period = 0.001', 'period = 0.001\nagents = 5'), 'agents as a number, not tables')
put('type_limits_string.toml', 'field `limits`: invalid type: string', sub(body1, 'limits = [2.0, 3.0]', 'limits = "2, 3"'), 'a string where a list belongs')
put('type_substeps_float.toml', 'field `substeps`: invalid type: floating point `2.5`', sub(body5, 'substeps = 2', 'substeps = 2.5'), 'a fraction of an integration step')
put('type_substeps_negative.toml', 'field `substeps`: invalid value: integer `-1`', sub(body5, 'substeps = 2', 'substeps = -1'), 'a negative count')
put('type_pose_short.toml', 'field `pose`: invalid length 2, expected an array of length 3', sub(body1, 'pose = [0.0, 0.0, 1.0471975511965976]', 'pose = [0.0, 0.0]'), 'a pose of two numbers')
put('type_date.toml', 'duration', sub(body1, 'duration = 60.0', 'duration = 1979-05-27T07:32:00Z'), 'a date where seconds belong')
# unknown and missing keys
put('unknown_top_key.toml', 'colour', sub(body1, 'period = 0.001', 'period = 0.001\ncolour = "blue"'), 'a key no scenario has')
put('unknown_robot_key.toml', 'wheels', sub(body1, 'v_max = 2.0', 'v_max = 2.0\nwheels = 3'), 'a key no robot has')
put('unknown_plant_kind.toml', 'unknown variant `submarine`', sub(body1, 'kind = "unicycles"', 'kind = "submarine"'), 'a plant kind that does not exist')
put('unknown_controller_kind.toml', 'unknown variant `telepathy`', sub(body1, 'kind = "unicycle_tracking"', 'kind = "telepathy"'), 'a controller kind that does not exist')
put('missing_id.toml', 'missing field `id`', body1.replace('id = "S1"\n', '', 1), 'no id')
put('missing_duration.toml', 'missing field `duration`', body1.replace('duration = 60.0\n', '', 1), 'no duration')
put('missing_plant.toml', 'missing field `plant`', body1.replace('[plant]\nkind = "unicycles"\n', '', 1), 'no plant')
put('missing_controller.toml', 'missing field `controller`', re.sub(r'\[agents\.controller\][\s\S]*?(?=\n\[criteria\])', '', body1, count=1), 'an agent without a controller')
# every bound: period, duration, substeps
for name, v, f in [('nan', 'nan', 'period'), ('inf', 'inf', 'period'), ('tiny', '1e-9', 'period'), ('huge', '1e308', 'period'), ('zero', '0.0', 'period'), ('negative', '-0.001', 'period')]:
    put(f'period_{name}.toml', f'field `{f}`', sub(body1, 'period = 0.001', f'period = {v}'), f'period = {v}')
for name, v in [('huge', '1e308'), ('too_long', '1e9'), ('negative', '-1.0'), ('below_one_period', '1e-5'), ('nan', 'nan')]:
    put(f'duration_{name}.toml', 'field `duration`', sub(body1, 'duration = 60.0', f'duration = {v}'), f'duration = {v}')
put('substeps_zero.toml', 'plant.substeps', sub(body5, 'substeps = 2', 'substeps = 0'), 'no integration step a period')
put('substeps_huge.toml', 'plant.substeps', sub(body5, 'substeps = 2', 'substeps = 1000000000'), 'a billion integration steps a period')
# masses, inertias, lengths
put('payload_mass_tiny.toml', 'plant.payload.mass', sub(body5, 'mass = 2.0', 'mass = 1e-300'), 'a payload of 1e-300 kg')
put('payload_mass_huge.toml', 'plant.payload.mass', sub(body5, 'mass = 2.0', 'mass = 1e300'), 'a payload of 1e300 kg')
put('payload_mass_negative.toml', 'plant.payload.mass', sub(body5, 'mass = 2.0', 'mass = -2.0'), 'a negative mass')
put('payload_inertia_tiny.toml', 'plant.payload.inertia', sub(body5, 'bar = 0.4', 'bar = 0.4\ninertia = 1e-30'), 'an inertia of 1e-30 kg·m²')
put('payload_bar_huge.toml', 'plant.payload.bar', sub(body5, 'bar = 0.4', 'bar = 1e12'), 'a bar of 1e12 m')
put('robot_base_mass_zero.toml', 'm_b', sub(body5, 'elbow = "negative"', 'elbow = "negative"\nparams = { m_b = 0.0 }'), 'a massless base')
put('robot_link_mass_huge.toml', 'm_1', sub(body5, 'elbow = "negative"', 'elbow = "negative"\nparams = { m_1 = 1e200 }'), 'a link of 1e200 kg')
put('robot_wheel_radius_tiny.toml', 'params.r', sub(body5, 'elbow = "negative"', 'elbow = "negative"\nparams = { r = 1e-12 }'), 'a wheel of 1e-12 m')
put('robot_inertia_nan.toml', 'i_b', sub(body5, 'elbow = "negative"', 'elbow = "negative"\nparams = { i_b = nan }'), 'a NaN inertia')
# gains, limits, rates
put('gain_kp_huge.toml', 'field `agents[0].controller.kp[0]`: must be from 0 to 1e9, got 1e12', sub(body5, 'kp = [100.0, 100.0, 100.0]', 'kp = [1e12, 100.0, 100.0]'), 'a stiffness of 1e12')
put('gain_kv_negative.toml', 'field `agents[0].controller.kv[0]`: must be from 0 to 1e9, got -20', sub(body5, 'kv = [20.0, 20.0, 20.0]', 'kv = [-20.0, 20.0, 20.0]'), 'negative damping')
put('gain_ee_stiffness_inf.toml', 'field `agents[0].controller.ee_stiffness`: must be a finite number', sub(body5, 'ee_stiffness = 200.0', 'ee_stiffness = inf'), 'an infinite stiffness')
put('gain_internal_force_huge.toml', 'field `agents[0].controller.internal_force`: must be a finite number from -1e9 to 1e9, got 1e300', sub(body5, 'internal_force = 1.0', 'internal_force = 1e300'), 'an internal force of 1e300 N')
put('gain_law_k_zero.toml', 'law.k', sub(body1, 'k = 20.0', 'k = 0.0'), 'a tracking gain of zero')
put('limits_zero.toml', 'limits[0]', sub(body1, 'limits = [2.0, 3.0]', 'limits = [0.0, 3.0]'), 'an actuator limit of zero')
put('limits_huge.toml', 'limits[1]', sub(body1, 'limits = [2.0, 3.0]', 'limits = [2.0, 1e300]'), 'an actuator limit of 1e300')
put('limits_wrong_length.toml', 'field `agents[0].limits`: needs 2 values, got 3', sub(body1, 'limits = [2.0, 3.0]', 'limits = [2.0, 3.0, 4.0]'), 'three limits for a two-input robot')
put('rate_wave_freq_inf.toml', 'reference.x.waves[0].freq`: must be a finite number', sub(body1, 'freq = 0.10471975511965977, phase', 'freq = inf, phase'), 'an infinite frequency')
put('rate_reference_rate_huge.toml', 'payload_reference.x.rate`: must be a finite number from -1e9 to 1e9, got 1e300', sub(body5, 'x = { offset = 0.5, rate = 0.1 }', 'x = { offset = 0.5, rate = 1e300 }'), 'a reference moving at 1e300 m/s')
put('rate_too_many_waves.toml', '65 terms; a coordinate sums at most 64', sub(body1, 'waves = [{ amp = 6.0, freq = 0.10471975511965977 }]', 'waves = [' + ', '.join(['{ amp = 0.01, freq = 1.0 }'] * 65) + ']'), '65 sine terms in one coordinate')
put('obstacles_too_many.toml', 'field `obstacles`', sub(body1, '[[agents]]', ''.join(f'[[obstacles]]\ncentre = [{100 + k}.0, 0.0]\ndetection = 1.0\navoidance = 0.5\n\n' for k in range(257)) + '[[agents]]'), '257 obstacles')
put('criteria_robot_distance_nan.toml', 'criteria.robot_distance', sub(body1, 'speed_limits = true', 'speed_limits = true\nrobot_distance = nan'), 'a NaN criterion bound')
put('criteria_recovery_within_nan.toml', 'criteria.recovery.within', sub(body1, 'speed_limits = true', 'speed_limits = true\nrecovery = { max = 0.1, within = nan }'), 'a NaN recovery window')
put('criteria_after_negative.toml', 'criteria.tracking_error.after', sub(body1, 'after = 30.0', 'after = -30.0'), 'a window that opens before the run')
put('obstacle_detection_inf.toml', 'obstacles[0].detection', sub(body1, '[[agents]]', '[[obstacles]]\ncentre = [3.0, 3.0]\ndetection = inf\navoidance = 0.5\n\n[[agents]]'), 'an obstacle seen from infinitely far')
put('faults_too_many.toml', 'field `faults`', sub(body1, '[criteria]', ''.join(f'[[faults]]\nagent = 0\nat = {1 + k}.0\nkind = "freeze"\n\n' for k in range(65)) + '[criteria]'), '65 injected faults')
put('controller_obstacles_too_many.toml', '257 obstacles; a law avoids at most 256', sub(body1, 'law = { k = 20.0, k_theta = 10.0 }', 'law = { k = 20.0, k_theta = 10.0 }\nobstacles = [' + ', '.join(f'{{ centre = [{100 + k}.0, 0.0], detection_radius = 1.0, avoidance_radius = 0.5 }}' for k in range(257)) + ']'), '257 obstacles in one controller')
put('position_base_nan.toml', 'field `agents[0].robot.base`: must be a finite number', sub(body5, 'base = [-0.1, 0.5, 0.0]', 'base = [nan, 0.5, 0.0]'), 'a base at NaN')
put('position_pose_huge.toml', 'plant.payload.pose', sub(body5, 'pose = [0.48, 0.02, 0.0]', 'pose = [1e300, 0.02, 0.0]'), 'a payload 1e300 m away')
put('speed_v_max_negative.toml', 'field `agents[0].robot.v_max`: must be from 1e-9 to 1e9 (> 0), got -2', sub(body1, 'v_max = 2.0', 'v_max = -2.0'), 'a negative speed limit')
put('runtime_hold_limit_negative.toml', 'field `runtime.hold_limit`: must be between 0 and 10 s, got -1', sub(body1, '[criteria]', '[runtime]\nhold_limit = -1.0\n\n[criteria]'), 'a negative hold budget')
put('runtime_hold_limit_huge.toml', 'field `runtime.hold_limit`: must be between 0 and 10 s, got 1e300', sub(body1, '[criteria]', '[runtime]\nhold_limit = 1e300\n\n[criteria]'), 'a hold budget of 1e300 s')
put('fault_agent_missing.toml', 'faults[0].agent', sub(body1, '[criteria]', '[[faults]]\nagent = 9\nat = 1.0\nkind = "kill"\n\n[criteria]'), 'a fault for an agent that does not exist')
put('fault_at_nan.toml', 'faults[0].at', sub(body1, '[criteria]', '[[faults]]\nagent = 0\nat = nan\nkind = "kill"\n\n[criteria]'), 'a fault at NaN s')
put('criteria_control_lost_negative.toml', 'criteria.control_lost', sub(body1, 'speed_limits = true', 'speed_limits = true\ncontrol_lost = -1.0'), 'a negative criterion bound')
# names and paths
put('id_path_escape.toml', 'field `id`', sub(body1, 'id = "S1"', 'id = "../../x"'), 'an id that would put the record outside runs/')
put('id_absolute_path.toml', 'field `id`', sub(body1, 'id = "S1"', 'id = "/etc/cron.d/x"'), 'an id that is an absolute path')
put('id_too_long.toml', 'field `id`', sub(body1, 'id = "S1"', 'id = "' + 'x' * 200 + '"'), 'an id of 200 characters')
put('name_duplicate.toml', 'agents[1].name', sub(body3, 'name = "east"', 'name = "west"'), 'two agents of one name')
put('name_newline.toml', 'agents[0].name', sub(body1, 'name = "robot"', 'name = "ro\\nbot"'), 'a name with a newline in it')
# agent count
agent = body1[body1.index('[[agents]]'):body1.index('[criteria]')]
put('agents_65.toml', 'field `agents`', body1[:body1.index('[[agents]]')] + ''.join(agent.replace('name = "robot"', f'name = "r{i}"') for i in range(65)), '65 agents: one more than the tick can name')
put('agents_none.toml', 'missing field `agents`', body1[:body1.index('[[agents]]')] + '[criteria]\n', 'no agents at all')
# nesting
put('deep_arrays.toml', 'recursion', 'id = "x"\nd = ' + '[' * 100000 + ']' * 100000 + '\n', 'arrays nested 100 000 deep')
put('deep_inline_tables.toml', 'recursion', 'id = "x"\n' + 'a = { ' * 20000 + 'b = 1' + ' }' * 20000 + '\n', 'inline tables nested 20 000 deep')
put('deep_dotted_keys.toml', 'recursion', '[' + '.'.join(['a'] * 50000) + ']\n', 'a table 50 000 keys deep')
put('long_line.toml', 'title', sub(body1, 'title = "Unicycle tracks a circle (thesis §5.2)"', 'title = ' + '"' + 'x' * 300000), 'a 300 kB line with an unclosed string')
for n, t in files.items():
    open(n, 'w', encoding='utf-8', newline='\n').write(t)
# bytes that are not UTF-8
open('syntax_not_utf8.toml', 'wb').write(b'# bytes that are not UTF-8\n# expect: stream did not contain valid UTF-8\nid = "\xff\xfe"\n')
# Special files a repository can hold: a symlink loop, a link to a device, a directory.
for name, target in [('loop_a.toml', 'loop_b.toml'), ('loop_b.toml', 'loop_a.toml'), ('link_to_dev_zero.toml', '/dev/zero')]:
    if os.path.lexists(name):
        os.remove(name)
    os.symlink(target, name)
os.makedirs('directory.toml', exist_ok=True)
open('directory.toml/README', 'w').write('a directory named like a scenario: refused as not a regular file\n')
print(f'{len(files) + 1} files, 3 links, 1 directory')
