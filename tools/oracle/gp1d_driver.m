% gp1d_driver(in, out): runs pilco-matlab's gp1d on every case of the JSON file `in`
% (written by fitc_cases.py) and writes the cases with their outputs to `out`
% (jsonencode: shortest round-trip digits, vectors flat); assemble_fixture.py turns
% that into the fixture.
function gp1d_driver(in, out)
  here = fileparts(mfilename('fullpath'));
  addpath(fullfile(here, '..', '..', '..', 'shared', 'anchors'));
  oracle_setup();
  spec = jsondecode(fileread(in));
  cases = spec.cases;
  txt = '';
  for c = 1:numel(cases)
    k = cases(c);
    if iscell(cases), k = cases{c}; end
    g = k.inputs.gpmodel;
    gpmodel.hyp = mat(g.hyp); gpmodel.inputs = mat(g.inputs);
    gpmodel.targets = mat(g.targets); gpmodel.induce = mat(g.induce);
    m = mat(k.inputs.m); s = mat(k.inputs.s);
    clear gp1d;  % its persistent cache is keyed on the hyper-parameters only
    [M, S, V, dMdm, dSdm, dVdm, dMds, dSds, dVds] = gp1d(gpmodel, m, s);
    o = struct('M', enc(M), 'S', enc(S), 'V', enc(V), 'dMdm', enc(dMdm), ...
               'dSdm', enc(dSdm), 'dVdm', enc(dVdm), 'dMds', enc(dMds), ...
               'dSds', enc(dSds), 'dVds', enc(dVds));
    one = jsonencode(struct('id', k.id, 'dims', k.dims, 'inputs', k.inputs), 'ConvertInfAndNaN', false);
    outs = jsonencode(o, 'ConvertInfAndNaN', false, 'PrettyPrint', false);
    one = [one(1:end-1) ',"outputs":' outs '}'];
    if c > 1, txt = [txt ',']; end
    txt = [txt one];
  end
  head = ['{"schema":"pilco-oracle-fixture/1","function":"gp1d",' ...
          '"call":"[M, S, V, dMdm, dSdm, dVdm, dMds, dSds, dVds] = gp1d(gpmodel, m, s)",' ...
          '"description":"Cart-pole-sized FITC cases (tools/oracle/fitc_cases.py) through pilco-matlab gp1d under Octave",' ...
          '"cases":['];
  fid = fopen(out, 'w'); fputs(fid, [head txt ']}']); fclose(fid);
end

function a = mat(v)
  % jsondecode gives nested row-major lists as arrays already; keep MATLAB shapes.
  a = v.data;
  sh = v.shape(:)';
  if numel(sh) == 3 && ndims(a) == 3, return; end
  a = reshape(a, sh);
end

function v = enc(a)
  v = struct('shape', size(a), 'data', a);
end
