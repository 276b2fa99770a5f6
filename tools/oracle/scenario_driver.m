% scenario_driver(fcn, in, out): runs pilco-matlab's scenario function `fcn` (the
% costs loss_dp, loss_cdp or the ODEs dynamics_dp, dynamics_cdp) on every case of the
% JSON file `in` (written by scenario_cases.py) and writes the cases' outputs to `out`
% (jsonencode: shortest round-trip digits, vectors flat); assemble_scenario.py turns
% that into the fixture.
function scenario_driver(fcn, in, out)
  here = fileparts(mfilename('fullpath'));
  anchors = fullfile(here, '..', '..', '..', 'shared', 'anchors');
  addpath(anchors);
  pilco = oracle_setup();
  addpath(fullfile(pilco, 'scenarios', 'doublePendulum'), ...
          fullfile(pilco, 'scenarios', 'cartDoublePendulum'));
  spec = jsondecode(fileread(in));
  cases = spec.cases;
  txt = '';
  for c = 1:numel(cases)
    k = cases(c);
    if iscell(cases), k = cases{c}; end
    if strncmp(fcn, 'dynamics', 8)
      z = mat(k.inputs.z); u = mat(k.inputs.u);
      if numel(u) == 2
        dz = dynamics_dp(0, z, @(t) u(1), @(t) u(2));
      else
        dz = dynamics_cdp(0, z, @(t) u(1));
      end
      o = struct('dz', enc(dz));
    else
      q = k.inputs.cost;
      cost = struct('p', mat(q.p), 'width', mat(q.width), 'expl', q.expl, ...
                    'angle', mat(q.angle), 'target', mat(q.target));
      m = mat(k.inputs.m); s = mat(k.inputs.s);
      [L, dLdm, dLds, S2] = feval(fcn, cost, m, s);
      o = struct('L', enc(L), 'dLdm', enc(dLdm), 'dLds', enc(dLds), 'S2', enc(S2));
    end
    outs = jsonencode(o, 'ConvertInfAndNaN', false, 'PrettyPrint', false);
    one = ['{"id":"' k.id '","outputs":' outs '}'];
    if c > 1, txt = [txt ',']; end
    txt = [txt one];
  end
  fid = fopen(out, 'w'); fputs(fid, ['{"cases":[' txt ']}']); fclose(fid);
end

function a = mat(v)
  a = reshape(v.data, v.shape(:)');
end

function v = enc(a)
  v = struct('shape', size(a), 'data', a);
end
